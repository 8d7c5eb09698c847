from glob import glob

from setuptools import find_packages, setup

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
    # mujoco: the simulated robot (hybrid_robot_dynamics/sim, hybrid_robot_sim); the core
    # library imports numpy only
    install_requires=['setuptools', 'numpy', 'pyyaml', 'mujoco'],
    # Not tests_require: colcon test / setuptools reject it nowadays.
    extras_require={'test': ['pytest', 'hypothesis']},
    zip_safe=True,
    maintainer='hybrid_robot_dynamics maintainers',
    maintainer_email='maintainers@example.com',
    description='Hybrid rigid-body robot dynamics library with ROS 2 (Jazzy) nodes.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'hybrid_robot_dynamics = hybrid_robot_dynamics.cli:main',
            'simulate = hybrid_robot_dynamics.cli:simulate_main',
            'inverse_dynamics_node = hybrid_robot_dynamics.ros.node:main',
            'setpoint_publisher = hybrid_robot_dynamics.ros.setpoint_publisher:main',
            'hybrid_robot_sim = hybrid_robot_dynamics.ros.sim_node:main',
            'actuator_controller = hybrid_robot_dynamics.ros.actuator_controller:main',
            'bag_record = hybrid_robot_dynamics.bag.cli:record_main',
            'bag_play = hybrid_robot_dynamics.bag.cli:play_main',
            'bag_process = hybrid_robot_dynamics.bag.cli:process_main',
            'bag_info = hybrid_robot_dynamics.bag.cli:info_main',
        ],
    },
)
