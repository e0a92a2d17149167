from setuptools import find_packages, setup

package_name = 'furuta_analysis'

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
    description='From a recorded bag to the signals, metrics and HTML reports of a run, and the inputs of the gap diagnosis (no rclpy).',
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
