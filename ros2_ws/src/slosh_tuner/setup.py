"""Setup script of the slosh_tuner package."""

from setuptools import find_packages, setup

package_name = 'slosh_tuner'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='slosh maintainers',
    maintainer_email='slosh@example.com',
    description=(
        'Metaheuristic PID tuning of the sloshing controller as a ROS 2 service, with a '
        'command-line client.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'tuner = slosh_tuner.node:main',
            'slosh-tuner = slosh_tuner.node:main',
            'slosh-tune = slosh_tuner.client:main',
        ],
    },
)
