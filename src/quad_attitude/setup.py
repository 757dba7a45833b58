import glob

from setuptools import find_packages, setup

package_name = 'quad_attitude'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob.glob('config/*')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='quad-vision maintainers',
    maintainer_email='maintainers@quad-vision.invalid',
    description='DCM attitude estimator, two-loop PID attitude controller, gain design.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'autopilot_node = quad_attitude.autopilot_node:main',
            'dcm_node = quad_attitude.dcm_node:main',
            'controller_node = quad_attitude.controller_node:main',
            'pid_design = quad_attitude.pid_design:main',
        ],
    },
)
