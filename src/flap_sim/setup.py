"""Packaging for flap_sim (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'flap_sim'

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
    description='Quasi-steady flapping-wing flight simulator: ROS-free core and the sim node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'sim = flap_sim.sim_node:main',
        ],
        'flap.commands': [
            'evaluate = flap_sim.commands:register_evaluate',
            'bench = flap_sim.commands:register_bench',
        ],
    },
)
