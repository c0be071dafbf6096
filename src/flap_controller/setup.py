"""Packaging for flap_controller (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'flap_controller'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.xml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flap maintainers',
    maintainer_email='flap@example.com',
    description=('Open-loop speed controller with zero-dihedral switching, recorder and '
                 'flight experiments.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'controller = flap_controller.controller_node:main',
            'recorder = flap_controller.recorder_node:main',
        ],
        'flap.commands': [
            'fly = flap_controller.commands:register_fly',
            'bag-analyze = flap_controller.commands:register_bag_analyze',
            'memory = flap_controller.memory:register_memory',
        ],
    },
)
