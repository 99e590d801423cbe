from setuptools import find_packages, setup

package_name = 'skyhook_plant'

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
    description='Quarter-car plant of the skyhook rig: model, road profiles, road node and plant node.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'road_node = skyhook_plant.road_node:main',
            'plant_node = skyhook_plant.plant_node:main',
        ],
    },
)
