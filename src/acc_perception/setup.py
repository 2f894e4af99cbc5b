"""Install script for the acc_perception ament_python package."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'acc_perception'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={PACKAGE: ['py.typed', 'models/*/*.json', 'models/*/*.safetensors']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    description='Deep-ensemble stereo headway estimator with Gaussian uncertainty.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'perception_node = acc_perception.perception_node:main',
        ],
        'acc.commands': [
            'train = acc_perception.cli:register_train',
            'evaluate = acc_perception.cli:register_evaluate',
            'calibrate = acc_perception.cli:register_calibrate',
        ],
    },
)
