from setuptools import find_packages, setup

package_name = 'furuta_dashboard'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['web/*.html', 'web/*.js', 'web/*.css']},
    include_package_data=True,
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools', 'tornado'],
    zip_safe=False,
    maintainer='Furuta developers',
    maintainer_email='dev@furuta.invalid',
    description='The operator dashboard node: live plots, parameter panels, recordings and '
                'experiments of the graph, served on this host.',
    license='Apache-2.0',
    entry_points={'console_scripts': [
            'furuta_dashboard = furuta_dashboard.dashboard_node:main'
        ]},
)
