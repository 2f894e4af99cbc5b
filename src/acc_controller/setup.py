"""Install script for the acc_controller ament_python package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'acc_controller'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    description='Chance-constrained stochastic MPC (OSQP) adaptive cruise controller.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'controller_node = acc_controller.controller_node:main',
        ],
        'acc.commands': [
            'mpc = acc_controller.cli:register',
        ],
    },
)
