from setuptools import find_packages
from setuptools import setup

package_name = 'usv_graph'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['fastdds_profile.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='USV formation maintainers',
    maintainer_email='maintainers@usv-formation.example.org',
    description='What every node of the USV formation graph shares: names, QoS, conversions, '
                'parameters, running.',
    license='Apache-2.0',
)
