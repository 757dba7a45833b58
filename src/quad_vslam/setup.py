import glob

from setuptools import find_packages, setup

package_name = 'quad_vslam'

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
    description='EKF monocular V-SLAM and camera capture node.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'camera_node = quad_vslam.camera_node:main',
            'vslam_node = quad_vslam.vslam_node:main',
            'image_compress = quad_vslam.image_compress:main',
            'calibrate = quad_vslam.calibrate:main',
        ],
    },
)
