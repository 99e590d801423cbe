from setuptools import find_packages, setup

package_name = 'skyhook_analysis'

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
    description='Analysis of the skyhook rig: averaging, delayed numerics, replica, live analysis, reports.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'analysis_node = skyhook_analysis.analysis_node:main',
            'paper_figures = skyhook_analysis.report.paper_figures:main',
            'skyhook-stability = skyhook_analysis.stability_cli:main',
        ],
    },
)
