from glob import glob

from setuptools import find_packages, setup

package_name = 'cdlr_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    package_data={package_name: ['data/*.yaml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('cdlr_sim/data/*.yaml')),
        ('share/' + package_name + '/launch', glob('launch/*.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='CDLR team',
    maintainer_email='cdlr@example.org',
    description='Robot model of the cable-driven lower-limb rehabilitation robot: configuration, kinematics, statics, stiffness, plant dynamics, sensor models, reference trajectories, simulated patient and the graph launcher.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'patient = cdlr_sim.patient_node:main',
            'graph = cdlr_sim.graph_launcher:main',
            'experiments = cdlr_sim.experiments.runner:main',
        ],
    },
)
