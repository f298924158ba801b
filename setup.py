"""Packaging of plow_slip_ros (ament_python); dependencies are declared here only."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'plow_slip_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
    ],
    python_requires='>=3.12',
    install_requires=[
        'numpy>=1.26',
        'scipy>=1.11',
        'pyyaml>=6',
        'matplotlib>=3.8',
        'mcap>=1.1',
        'rosbags>=0.10',
        'dask[distributed]>=2024.1',   # plow-slip batch (pip picked 2026.11.0 on Python 3.12)
        'pyarrow>=14',                 # Parquet tables of plow-slip batch (pip: 26.0.1)
    ],
    extras_require={
        # ROS 2 Jazzy from PyPI wheels; skipped when rclpy comes from /opt/ros/jazzy.
        'ros': ['ros-jazzy-rclpy[fastrtps]', 'ros-jazzy-common-interfaces'],
        'test': ['pytest>=7', 'pytest-xdist>=3', 'hypothesis>=6', 'flake8>=6',
                 'pydocstyle>=6'],
    },
    zip_safe=True,
    maintainer='plow_slip_ros developers',
    description='Quasi-static slip model of a plowing unit with a ROS 2 steering feed-forward.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plow-slip = plow_slip_ros.cli.main:main',
            'slip_node = plow_slip_ros.ros.node:main',
        ],
    },
)
