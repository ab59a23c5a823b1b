from glob import glob

from setuptools import find_packages, setup

package_name = 'cdlr_safety'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='CDLR team',
    maintainer_email='cdlr@example.org',
    description='Safety evaluation (safety performance factors, S_struc, S_use = S_index) and the independent safety supervisor node of the CDLR.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'supervisor = cdlr_safety.supervisor_node:main',
            'safety_analysis = cdlr_safety.analysis_cli:main',
            'safety_maps = cdlr_safety.maps_cli:main',
        ],
    },
)
