from setuptools import find_packages, setup

package_name = 'furuta_bag'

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
    description='rosbag2 bags written crash-safe and read back, and rig logs (CSV, .mat) imported as bags (no rclpy).',
    license='Apache-2.0',
    entry_points={'console_scripts': []},
)
