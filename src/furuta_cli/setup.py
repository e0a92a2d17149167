from setuptools import find_packages, setup

package_name = 'furuta_cli'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='Furuta developers',
    maintainer_email='dev@furuta.invalid',
    description='The furuta command: one verb per job, calling into the packages below it.',
    license='Apache-2.0',
    entry_points={'console_scripts': [
            'furuta = furuta_cli.cli:main'
        ]},
)
