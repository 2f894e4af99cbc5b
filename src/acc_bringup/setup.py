"""Install script for the acc_bringup ament_python package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'acc_bringup'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['py.typed']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    description='Application layer of the ACC stack: the acc command, running the graph '
                '(acc run, acc replay, the launch file), the in-process closed loop and the '
                'evaluation (acc cases, metrics, reports, plots).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'acc = acc_bringup.cli:main',
        ],
        'acc.commands': [
            'run = acc_bringup.commands:register_run',
            'replay = acc_bringup.commands:register_replay',
            'batch = acc_bringup.commands:register_batch',
            'cases = acc_bringup.commands:register_cases',
            'report = acc_bringup.report:register',
            'bench = acc_bringup.benchmarks:register',
            'stress = acc_bringup.commands:register_stress',
            'lead-replay = acc_bringup.commands:register_lead_replay',
        ],
    },
)
