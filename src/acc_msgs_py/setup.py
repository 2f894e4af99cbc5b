"""Install script for the acc_msgs_py ament_python package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'acc_msgs_py'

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
    description='Topic contract, message converters, dataset format and rosbag2/MCAP bag '
                'I/O for the uncertainty-aware ACC stack.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder_node = acc_msgs_py.recorder_node:main',
        ],
        'acc.commands': [
            'bag = acc_msgs_py.cli:register',
        ],
    },
)
