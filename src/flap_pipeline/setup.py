"""Packaging for flap_pipeline (ament_python)."""

from setuptools import find_packages, setup

PACKAGE = 'flap_pipeline'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='flap maintainers',
    maintainer_email='flap@example.com',
    description=("The flap command (one entry point for every package's subcommands) and the "
                 'report of a whole pipeline run.'),
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'flap = flap_pipeline.cli:main',
        ],
        'flap.commands': [
            'report = flap_pipeline.report:register_report',
            'publish = flap_pipeline.publish:register_publish',
        ],
    },
)
