"""ament_python / setuptools build of panto_ros (works with and without ROS 2)."""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'panto_ros'


def _tree(folder):
    """data_files entries that install folder/** under share/panto_ros/folder."""
    entries = []
    for root, _dirs, files in os.walk(folder):
        paths = [os.path.join(root, f) for f in files if not f.endswith('.pyc')]
        if paths:
            entries.append((os.path.join('share', package_name, root), paths))
    return entries


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['data/*', 'data/**/*', 'view/static/*']},
    include_package_data=True,
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ] + _tree('config'),
    python_requires='>=3.10',
    # Floors are the versions Ubuntu 24.04 (ROS 2 Jazzy) and Debian 12 ship as apt packages.
    install_requires=['numpy>=1.24', 'scipy>=1.10', 'pyyaml>=5.4', 'matplotlib>=3.6', 'tqdm>=4.60'],
    extras_require={
        'dds': ['cyclonedds>=0.10.2'],
        'bag': ['rosbags>=0.11', 'mcap>=1.1'],
        'can': ['python-can>=4.2', 'cantools>=39'],
        'cluster': ['dask[distributed]>=2023.1'],
        # websockets 13 is the first with the asyncio server API used here (HTTP and WebSocket on
        # one port); Ubuntu 24.04 / Debian 12 ship 10.4, so pip it.
        'view': ['websockets>=13', 'rosbags>=0.11'],
        'diagnose': ['threadpoolctl>=3.1'],
        # panto security (keystore of the secured HIL graph); Debian 12 ships 38.0.4
        'security': ['cryptography>=38'],
        # the compiled batch stepper (sim/compiled.py); Debian 12 ships python3-numba 0.56,
        # Ubuntu 24.04 0.58
        'fast': ['numba>=0.56'],
        'test': [
            'pytest>=7', 'cyclonedds>=0.10.2', 'rosbags>=0.11', 'python-can>=4.2',
            'cantools>=39', 'mcap>=1.1', 'mcap-ros2-support>=0.5', 'dask[distributed]>=2023.1',
            'tqdm>=4.60', 'websockets>=13', 'threadpoolctl>=3.1', 'cryptography>=38', 'numba>=0.56',
        ],
    },
    zip_safe=True,
    maintainer='panto_ros developers',
    maintainer_email='panto-ros@example.invalid',
    description='Pantograph damper hardware-in-the-loop simulation as ROS 2 nodes',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'panto = panto_ros.cli:main',
            'sim_node = panto_ros.nodes.sim_node:main',
            'catenary_node = panto_ros.nodes.catenary_node:main',
            'damper_node = panto_ros.nodes.damper_node:main',
            'recorder_node = panto_ros.nodes.recorder_node:main',
            'damper_bridge_node = panto_ros.nodes.damper_bridge_node:main',
            'bench_emulator = panto_ros.bench.emulator:main',
        ],
    },
)
