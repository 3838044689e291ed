"""Setup script of the slosh_model package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'slosh_model'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    package_data={package_name: ['*.yaml', 'py.typed', 'config/systems/*.yaml',
                                'config/urdf/*.urdf']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        # The model parameters, also under share/ for non-Python users.
        ('share/' + package_name + '/config', glob(package_name + '/*.yaml')),
        ('share/' + package_name + '/config/systems',
         glob(package_name + '/config/systems/*.yaml')),
        ('share/' + package_name + '/config/urdf', glob(package_name + '/config/urdf/*.urdf')),
    ],
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='slosh maintainers',
    maintainer_email='slosh@example.com',
    description=(
        'Physics and math of the slosh project: tank-liquid pendulum model, partial '
        'inverse dynamics, closed-loop simulation, constraint checks and PID tuning. Pure'
        ' Python, no ROS.'
    ),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'model = slosh_model.cli:main',
            'slosh-model = slosh_model.cli:main',
        ],
    },
)
