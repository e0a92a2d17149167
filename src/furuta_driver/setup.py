from setuptools import find_packages, setup

package_name = 'furuta_driver'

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
    description='Hardware driver node for a real Furuta pendulum rig.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'furuta_driver_node = furuta_driver.driver_node:main',
            'furuta_device_emulator = furuta_driver.emulator:main',
        ],
    },
)
