"""Setup script of the slosh_bringup package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'slosh_bringup'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='slosh maintainers',
    maintainer_email='slosh@example.com',
    description=(
        'The pour: starts the slosh nodes, tunes, tilts forward and back, records and gives '
        'the verdict, without ROS launch.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'pour = slosh_bringup.pour:main',
            'slosh-pour = slosh_bringup.pour:main',
        ],
    },
)
