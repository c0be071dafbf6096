"""Packaging for flap_optimizer (ament_python)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'flap_optimizer'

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
    description=('NSGA-II gait search over headless simulator instances, and innovization '
                 'analysis.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'optimizer = flap_optimizer.optimizer_node:main',
        ],
        'flap.commands': [
            'optimize = flap_optimizer.commands:register_optimize',
            'resume = flap_optimizer.commands:register_resume',
            'analyze = flap_optimizer.innovization.cli:register_analyze',
            'baseline = flap_optimizer.innovization.cli:register_baseline',
            'extend = flap_optimizer.innovization.cli:register_extend',
            'calibrate = flap_optimizer.innovization.cli:register_calibrate',
            'families = flap_optimizer.innovization.cli:register_families',
        ],
    },
)
