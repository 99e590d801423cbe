from glob import glob

from setuptools import find_packages, setup

package_name = 'skyhook_analysis'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='skyhook rig developers',
    maintainer_email='skyhook-rig@example.com',
    description='Analysis, recording, replay and launch of the skyhook rig.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rig = skyhook_analysis.launcher:main',
            'analysis_node = skyhook_analysis.analysis_node:main',
            'paper_figures = skyhook_analysis.paper_figures:main',
            'recorder = skyhook_analysis.recorder_node:main',
            'replay = skyhook_analysis.replay_node:main',
            'compare_commands = skyhook_analysis.bag_tools:compare_main',
            'skyhook-compare = skyhook_analysis.bag_tools:compare_main',
            'rebuild_metadata = skyhook_analysis.bag_tools:rebuild_main',
            'bag_info = skyhook_analysis.bag_tools:info_main',
        ],
    },
)
