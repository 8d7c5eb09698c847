import sys
from glob import glob

from setuptools import Distribution, find_packages, setup

build_scripts = Distribution().get_command_class('build_scripts')


class BuildScripts(build_scripts):
    """setuptools writes a script's Python shebang as ``#!python`` for a wheel installer to
    fix; ``setup.py install`` (colcon's ament_python build) leaves it so. Write the
    interpreter that builds, as the console scripts get."""

    def copy_scripts(self):
        outfiles, updated = super().copy_scripts()
        for path in outfiles:
            with open(path, encoding='utf-8') as fh:
                text = fh.read()
            if text.startswith('#!python'):
                with open(path, 'w', encoding='utf-8') as fh:
                    fh.write('#!' + sys.executable + text[len('#!python'):])
        return outfiles, updated

package_name = 'hybrid_robot_dynamics'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    # The node executables are scripts, not console_scripts: their first line blocks SIGINT
    # and SIGTERM before the heavy imports (hybrid_robot_dynamics.ros.runtime takes them).
    scripts=['scripts/inverse_dynamics_node', 'scripts/setpoint_publisher',
             'scripts/hybrid_robot_sim', 'scripts/actuator_controller'],
    cmdclass={'build_scripts': BuildScripts},
    # mcap: the bag verbs' MCAP reader/writer; zstandard, lz4: chunk compression (imported
    # by mcap and by the bulk writer); mujoco: the simulated robot (hybrid_robot_dynamics/sim,
    # hybrid_robot_sim); scipy, cvxpy, clarabel: ``identify`` (hybrid_robot_dynamics/
    # identification: zero-phase filters, the semidefinite fit and its solver). The core
    # library imports numpy only.
    install_requires=['setuptools', 'numpy', 'pyyaml', 'mcap', 'zstandard', 'lz4', 'mujoco',
                      'scipy', 'cvxpy', 'clarabel'],
    # Not tests_require: colcon test / setuptools reject it nowadays.
    extras_require={'test': ['pytest', 'hypothesis', 'mcap-ros2-support', 'rosbags']},
    zip_safe=True,
    maintainer='hybrid_robot_dynamics maintainers',
    maintainer_email='maintainers@example.com',
    description='Hybrid rigid-body robot dynamics library with ROS 2 (Jazzy) nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hybrid_robot_dynamics = hybrid_robot_dynamics.cli:main',
            'simulate = hybrid_robot_dynamics.cli:simulate_main',
            'bag_record = hybrid_robot_dynamics.bag.cli:record_main',
            'bag_play = hybrid_robot_dynamics.bag.cli:play_main',
            'bag_process = hybrid_robot_dynamics.bag.cli:process_main',
            'bag_info = hybrid_robot_dynamics.bag.cli:info_main',
        ],
    },
)
