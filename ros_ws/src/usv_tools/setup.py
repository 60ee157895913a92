from setuptools import find_packages
from setuptools import setup

package_name = 'usv_tools'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', ['launch/mission.launch.py']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='USV formation maintainers',
    maintainer_email='maintainers@usv-formation.example.org',
    description='Command-line tools for the USV formation workspace.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'echo = usv_tools.echo:main',
            'recorder = usv_tools.recorder:main',
            'analyze = usv_tools.analyze:main',
            'mission = usv_tools.mission:entry_point',
        ],
    },
)
