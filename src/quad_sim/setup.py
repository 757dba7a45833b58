import glob

from setuptools import find_packages, setup

package_name = 'quad_sim'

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
    description='Quadrotor simulator and rosbag2 record/replay tools.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'sim_node = quad_sim.sim_node:main',
            'bag_record = quad_sim.bag.record:main',
            'bag_play = quad_sim.bag.play:main',
            'bag_info = quad_sim.bag.info:main',
            'bag_import = quad_sim.bag.importer:main',
            'evaluate = quad_sim.evaluation.cli:main',
            'rotation_sequence = quad_sim.rotation_sequence:main',
            'live_view = quad_sim.live_view:main',
        ],
    },
)
