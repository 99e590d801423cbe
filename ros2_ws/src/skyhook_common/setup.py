from setuptools import find_packages, setup

package_name = 'skyhook_common'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['fastdds_profile.xml']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='skyhook rig developers',
    maintainer_email='skyhook-rig@example.com',
    description='Shared contract of the skyhook rig: topics, wire format, delay models, rclpy adapter, node support.',
    license='Apache-2.0',
    entry_points={
    },
)
