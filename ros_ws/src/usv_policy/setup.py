from setuptools import find_packages, setup

package_name = 'usv_policy'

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
    description='Distributed DDPG trainer, TorchScript actors and evaluator for USV formations.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'train = usv_policy.train:main',
            'chain_tune = usv_policy.chain_tuning:main',
            'evaluate = usv_policy.evaluate:main',
            'leader = usv_policy.leader_node:main',
            'follower = usv_policy.follower_node:main',
            'fleet = usv_policy.fleet_node:main',
        ],
    },
)
