from glob import glob

from setuptools import find_packages, setup

package_name = 'skyhook_bringup'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
        ('share/' + package_name + '/config', glob('config/*.yaml') + glob('config/*.json')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='skyhook rig developers',
    maintainer_email='skyhook-rig@example.com',
    description='Bringup of the skyhook rig: rig.launch.py, parameter files, the rig plan and launcher.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'rig = skyhook_bringup.launcher:main',
        ],
    },
)
