from setuptools import find_packages, setup

package_name = 'furuta_bench'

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
    description='The echo floor nodes: a bare two-process rclpy echo with the loop\'s QoS and '
                'message types, the floor furuta bench holds the control loop to.',
    license='Apache-2.0',
    entry_points={'console_scripts': [
            'furuta_echo_source = furuta_bench.echo_floor:source_main',
            'furuta_echo_reply = furuta_bench.echo_floor:reply_main',
        ]},
)
