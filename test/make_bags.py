#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Writes the recordings test_bags imports: a ROS 1 .bag (through Debian's python3-rosbag, the reference writer) or a
ROS 2 bag folder (metadata.yaml + an sqlite3 .db3 of CDR messages encoded here, independently of the C++ decoder).

  make_bags.py ros1|ros2 OUT --sequence DIR [--count N] [--poses FILE] [--pose-source odom|tf]
               [--compression none|bz2|lz4] [--odom-count K] [--short-data I] [--big-endian]

The clouds are the sequence's scans/NNNNNN.pcd (binary PCDs; their fields and bytes as they are) stamped with
times.txt; poses (KITTI map_T_sensor) go out as nav_msgs/Odometry of base_link on /odom or as /tf map -> base_link,
with /tf_static base_link -> lidar (a fixed mounting), so that the importer has to chain them back.
--odom-count K: odometry for the first K clouds only. --short-data I: cloud I carries one point's bytes too few.
--big-endian: ROS 2 messages in big-endian CDR.
--ouster: each scan re-laid as an organised big-endian Ouster-style cloud (2 rows: the points, then as many NaN
returns; 48-byte records x y z . t reflectivity ring ambient range, rows padded by 16 bytes) with t = i us,
reflectivity = int(intensity), ring = i % 64 for point i."""
import argparse
import math
import os
import sqlite3
import struct
import sys

DATATYPES = {('F', 4): 7, ('F', 8): 8, ('U', 1): 2, ('I', 1): 1, ('U', 2): 4, ('I', 2): 3, ('U', 4): 6, ('I', 4): 5}


def read_pcd(path):
    with open(path, 'rb') as f:
        header = {}
        while True:
            line = f.readline().decode('ascii').strip()
            if not line or line.startswith('#'):
                continue
            key, _, value = line.partition(' ')
            header[key] = value.split()
            if key == 'DATA':
                break
        if header['DATA'][0] != 'binary':
            raise SystemExit('%s: only binary PCDs' % path)
        fields, offset = [], 0
        for name, size, kind, count in zip(header['FIELDS'], header['SIZE'], header['TYPE'], header['COUNT']):
            fields.append((name, offset, DATATYPES[(kind, int(size))], int(count)))
            offset += int(size) * int(count)
        width, height = int(header['WIDTH'][0]), int(header['HEIGHT'][0])
        data = f.read(offset * width * height)
        return fields, offset, width, height, data


def read_poses(path):
    poses = []
    for line in open(path):
        v = [float(x) for x in line.split()]
        if v:
            poses.append([v[0:4], v[4:8], v[8:12], [0.0, 0.0, 0.0, 1.0]])
    return poses


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def inverse(t):
    r = [[t[j][i] for j in range(3)] for i in range(3)]
    p = [-sum(r[i][k] * t[k][3] for k in range(3)) for i in range(3)]
    return [r[0] + [p[0]], r[1] + [p[1]], r[2] + [p[2]], [0.0, 0.0, 0.0, 1.0]]


def quaternion(t):
    """x, y, z, w of the rotation of t (Shepperd's method)."""
    m = t
    tr = m[0][0] + m[1][1] + m[2][2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        return ((m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, 0.25 * s)
    if m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2]) * 2
        return (0.25 * s, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s)
    if m[1][1] > m[2][2]:
        s = math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2]) * 2
        return ((m[0][1] + m[1][0]) / s, 0.25 * s, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s)
    s = math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1]) * 2
    return ((m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, 0.25 * s, (m[1][0] - m[0][1]) / s)


# The mounting of the lidar on base_link (base_link_T_lidar): 30 degrees of yaw, 1.2 m up, 0.3 m forward.
MOUNT = [[math.cos(0.5236), -math.sin(0.5236), 0.0, 0.3], [math.sin(0.5236), math.cos(0.5236), 0.0, 0.0],
         [0.0, 0.0, 1.0, 1.2], [0.0, 0.0, 0.0, 1.0]]


def stamp_of(text):
    """(sec, nsec) of a decimal time string, exactly."""
    sec, _, frac = text.strip().partition('.')
    frac = (frac + '000000000')[:9]
    return int(sec), int(frac)


def ouster(fields, step, width, data):
    """The scan (x y z intensity float32 records) as an organised big-endian Ouster-style cloud."""
    assert [f[0] for f in fields][:4] == ['x', 'y', 'z', 'intensity'] and step == 16
    out = [('x', 0, 7, 1), ('y', 4, 7, 1), ('z', 8, 7, 1), ('t', 20, 6, 1), ('reflectivity', 24, 4, 1),
           ('ring', 26, 4, 1), ('ambient', 28, 4, 1), ('range', 32, 6, 1)]
    rows = bytearray()
    for i in range(width):
        x, y, z, intensity = struct.unpack_from('<4f', data, 16 * i)
        rows += struct.pack('>3f8xIHHHxxI12x', x, y, z, i * 1000, int(intensity), i % 64, 7, 1234)
    rows += b'\xee' * 16
    nan = bytearray()
    for i in range(width):
        nan += struct.pack('>3f8xIHHHxxI12x', float('nan'), float('nan'), float('nan'), 0, 0, 0, 0, 0)
    nan += b'\xee' * 16
    return out, 48, width, 2, bytes(rows + nan)


def frames(args):
    poses = read_poses(os.path.join(args.sequence, args.poses))
    times = [l for l in open(os.path.join(args.sequence, 'times.txt')) if l.strip()]
    for i in range(args.count):
        fields, step, width, height, data = read_pcd(os.path.join(args.sequence, 'scans', '%06d.pcd' % i))
        if i == args.short_data:
            data = data[:-step]
        if args.ouster:
            fields, step, width, height, data = ouster(fields, step, width, data)
        yield i, stamp_of(times[i]), fields, step, width, height, data, matmul(poses[i], inverse(MOUNT))


# ---- ROS 1 ----------------------------------------------------------------------------------------------------

def write_ros1(args):
    import rosbag
    import rospy
    from geometry_msgs.msg import TransformStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import PointCloud2, PointField
    from tf2_msgs.msg import TFMessage

    def transform(parent, child, sec, nsec, t):
        m = TransformStamped()
        m.header.stamp = rospy.Time(sec, nsec)
        m.header.frame_id, m.child_frame_id = parent, child
        m.transform.translation.x, m.transform.translation.y, m.transform.translation.z = t[0][3], t[1][3], t[2][3]
        q = quaternion(t)
        m.transform.rotation.x, m.transform.rotation.y, m.transform.rotation.z, m.transform.rotation.w = q
        return m

    bag = rosbag.Bag(args.out, 'w', compression=args.compression)
    first = None
    for i, (sec, nsec), fields, step, width, height, data, base in frames(args):
        if first is None:
            first = (sec, nsec)
            bag.write('/tf_static', TFMessage([transform('base_link', 'lidar', sec, nsec, MOUNT)]), rospy.Time(sec, nsec))
        c = PointCloud2()
        c.header.stamp = rospy.Time(sec, nsec)
        c.header.frame_id = 'lidar'
        c.height, c.width = height, width
        c.fields = [PointField(n, o, d, k) for n, o, d, k in fields]
        c.is_bigendian, c.point_step, c.row_step = args.ouster, step, step * width + (16 if args.ouster else 0)
        c.data, c.is_dense = data, True
        if args.pose_source == 'odom':
            if i < args.odom_count:
                o = Odometry()
                o.header.stamp = rospy.Time(sec, nsec)
                o.header.frame_id, o.child_frame_id = 'map', 'base_link'
                p = o.pose.pose
                p.position.x, p.position.y, p.position.z = base[0][3], base[1][3], base[2][3]
                p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = quaternion(base)
                bag.write('/odom', o, rospy.Time(sec, nsec))
        else:
            bag.write('/tf', TFMessage([transform('map', 'base_link', sec, nsec, base)]), rospy.Time(sec, nsec))
        bag.write('/points', c, rospy.Time(sec, nsec) + rospy.Duration(0, 50000000))
    bag.close()


# ---- ROS 2 ----------------------------------------------------------------------------------------------------

class Cdr:
    def __init__(self, big):
        self.big = big
        self.out = bytearray(b'\x00\x00\x00\x00' if big else b'\x00\x01\x00\x00')

    def put(self, fmt, *v):
        size = struct.calcsize('<' + fmt)
        self.out += b'\x00' * ((-(len(self.out) - 4)) % size)
        self.out += struct.pack(('>' if self.big else '<') + fmt, *v)

    def string(self, s):
        b = s.encode() + b'\x00'
        self.put('I', len(b))
        self.out += b

    def header(self, sec, nsec, frame):
        self.put('i', sec)
        self.put('I', nsec)
        self.string(frame)

    def pose(self, t):
        for v in (t[0][3], t[1][3], t[2][3]) + quaternion(t):
            self.put('d', v)


def write_ros2(args):
    os.makedirs(args.out, exist_ok=True)
    name = os.path.basename(os.path.normpath(args.out))
    db_path = os.path.join(args.out, name + '_0.db3')
    if os.path.exists(db_path):
        os.remove(db_path)
    db = sqlite3.connect(db_path)
    db.execute('CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, '
               'serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL)')
    db.execute('CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, '
               'timestamp INTEGER NOT NULL, data BLOB NOT NULL)')
    topics = {'/points': (1, 'sensor_msgs/msg/PointCloud2'), '/odom': (2, 'nav_msgs/msg/Odometry'),
              '/tf': (3, 'tf2_msgs/msg/TFMessage'), '/tf_static': (4, 'tf2_msgs/msg/TFMessage')}
    for topic, (i, kind) in topics.items():
        db.execute('INSERT INTO topics VALUES (?, ?, ?, ?, ?)', (i, topic, kind, 'cdr', ''))

    def put(topic, ns, data):
        db.execute('INSERT INTO messages(topic_id, timestamp, data) VALUES (?, ?, ?)', (topics[topic][0], ns, bytes(data)))

    def tf(parent, child, sec, nsec, t):
        m = Cdr(args.big_endian)
        m.put('I', 1)
        m.header(sec, nsec, parent)
        m.string(child)
        m.pose(t)
        return m.out

    first = None
    for i, (sec, nsec), fields, step, width, height, data, base in frames(args):
        ns = sec * 1000000000 + nsec
        if first is None:
            first = ns
            put('/tf_static', ns, tf('base_link', 'lidar', sec, nsec, MOUNT))
        c = Cdr(args.big_endian)
        c.header(sec, nsec, 'lidar')
        c.put('I', height)
        c.put('I', width)
        c.put('I', len(fields))
        for n, o, d, k in fields:
            c.string(n)
            c.put('I', o)
            c.put('B', d)
            c.put('I', k)
        c.put('B', 1 if args.ouster else 0)
        c.put('I', step)
        c.put('I', step * width + (16 if args.ouster else 0))
        c.put('I', len(data))
        c.out += data
        c.put('B', 1)
        if args.pose_source == 'odom':
            if i < args.odom_count:
                o = Cdr(args.big_endian)
                o.header(sec, nsec, 'map')
                o.string('base_link')
                o.pose(base)
                for _ in range(36 + 6 + 36):
                    o.put('d', 0.0)
                put('/odom', ns, o.out)
        else:
            put('/tf', ns, tf('map', 'base_link', sec, nsec, base))
        put('/points', ns + 50000000, c.out)
    db.commit()
    db.close()
    with open(os.path.join(args.out, 'metadata.yaml'), 'w') as f:
        f.write('rosbag2_bagfile_information:\n  version: 4\n  storage_identifier: sqlite3\n'
                '  relative_file_paths:\n    - %s_0.db3\n' % name)


def main():
    p = argparse.ArgumentParser()
    p.add_argument('format', choices=['ros1', 'ros2'])
    p.add_argument('out')
    p.add_argument('--sequence', required=True)
    p.add_argument('--count', type=int, default=30)
    p.add_argument('--poses', default='optimized_poses.txt')
    p.add_argument('--pose-source', choices=['odom', 'tf'], default='odom')
    p.add_argument('--compression', choices=['none', 'bz2', 'lz4'], default='none')
    p.add_argument('--odom-count', type=int, default=sys.maxsize)
    p.add_argument('--short-data', type=int, default=-1)
    p.add_argument('--big-endian', action='store_true')
    p.add_argument('--ouster', action='store_true')
    args = p.parse_args()
    (write_ros1 if args.format == 'ros1' else write_ros2)(args)


if __name__ == '__main__':
    main()
