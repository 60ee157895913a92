from setuptools import find_packages, setup

package_name = 'usv_formation'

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
    maintainer='USV formation team',
    maintainer_email='engineering@usv-formation.dev',
    description='ROS-free USV formation core: kinematics, formations, MDP, metrics, baseline.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [],
    },
)
