from glob import glob

from setuptools import find_packages, setup

package_name = 'furuta_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The parameter files live in the repository's params/ folder.
        ('share/' + package_name + '/params', glob('../../params/*.yaml')),
        ('share/' + package_name + '/scenarios', glob('../../scenarios/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Furuta developers',
    maintainer_email='dev@furuta.invalid',
    description='Runs of the node graph: scenarios, the run engine, in-process runs, validations, the bench.',
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
