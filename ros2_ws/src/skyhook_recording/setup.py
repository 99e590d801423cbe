from setuptools import find_packages, setup

package_name = 'skyhook_recording'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='skyhook rig developers',
    maintainer_email='skyhook-rig@example.com',
    description='Recording and replay of the skyhook rig: rosbag2 MCAP bags, recorder, replay, live view, bag tools.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder_node = skyhook_recording.recorder_node:main',
            'replay_node = skyhook_recording.replay_node:main',
            'live_view_node = skyhook_recording.live_view_node:main',
            'bag_info = skyhook_recording.verbs.info:main',
            'bag_compare = skyhook_recording.verbs.compare:main',
            'bag_rebuild = skyhook_recording.verbs.rebuild:main',
        ],
    },
)
