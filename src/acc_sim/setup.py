"""Install script for the acc_sim ament_python package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'acc_sim'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['py.typed', 'scenarios/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    description='Longitudinal car-following simulator: plant, lead profiles, stereo '
                'rendering, scenarios, dataset generation, sim_node and replay_node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim_node = acc_sim.sim_node:main',
            'replay_node = acc_sim.replay_node:main',
        ],
        'acc.commands': [
            'render = acc_sim.cli:register_render',
            'dataset = acc_sim.cli:register_dataset',
        ],
    },
)
