from glob import glob

from setuptools import find_packages, setup

package_name = 'skyhook_campaign'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/campaigns', glob('campaigns/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='skyhook rig developers',
    maintainer_email='skyhook-rig@example.com',
    description='Campaigns of the skyhook rig: grids of numerics and replica runs on Dask, into one table.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'skyhook-campaign = skyhook_campaign.cli:main',
            'skyhook-campaign-worker = skyhook_campaign.worker:main',
        ],
    },
)
