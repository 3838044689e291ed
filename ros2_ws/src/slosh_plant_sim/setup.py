"""Setup script of the slosh_plant_sim package."""

from setuptools import find_packages, setup

package_name = 'slosh_plant_sim'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', ['config/plant_sim.yaml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='slosh maintainers',
    maintainer_email='slosh@example.com',
    description=(
        'Simulated robot arm carrying a liquid tank: publishes /joint_states and /clock, '
        'takes efforts on /effort_controller/commands.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant_sim = slosh_plant_sim.node:main',
            'slosh-plant-sim = slosh_plant_sim.node:main',
        ],
    },
)
