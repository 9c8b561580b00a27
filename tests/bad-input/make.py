#!/usr/bin/env python3
"""Writes the hostile-input corpus next to this script. tests/bad_input.rs runs bonvol on every file
listed in expected.toml (kept by hand: file, how it is passed, the fragment its error must contain).
The files are committed, so the tests need no Python; re-run this after changing a case."""
import base64, gzip, os, struct, zlib

here = os.path.dirname(os.path.abspath(__file__))
def w(name, data):
    path = os.path.join(here, name)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, 'wb') as f:
        f.write(data if isinstance(data, bytes) else data.encode())

nrrd = lambda fields, data=b'': ('NRRD0004\n' + ''.join(f'{k}: {v}\n' for k, v in fields) + '\n').encode() + data
base = [('type', 'uint8'), ('dimension', '3'), ('sizes', '4 4 4'), ('encoding', 'raw')]
w('nrrd_truncated.nrrd', nrrd(base, bytes(10)))
w('nrrd_lying_sizes.nrrd', nrrd([('type', 'uint8'), ('dimension', '3'), ('sizes', '40 40 40'), ('encoding', 'raw')], bytes(64)))
w('nrrd_zero_size.nrrd', nrrd([('type', 'uint8'), ('dimension', '3'), ('sizes', '4 0 4'), ('encoding', 'raw')]))
w('nrrd_overflow.nrrd', nrrd([('type', 'double'), ('dimension', '3'), ('sizes', '99999999999 99999999999 99999999999'), ('endian', 'little'), ('encoding', 'raw')]))
w('nrrd_bad_gzip.nrrd', nrrd([('type', 'uint8'), ('dimension', '3'), ('sizes', '4 4 4'), ('encoding', 'gzip')], b'\x1f\x8b\x08\x00garbage-not-deflate'))
w('nrrd_non_numeric.nrrd', nrrd([('type', 'uint8'), ('dimension', '3'), ('sizes', 'four 4 4'), ('encoding', 'raw')], bytes(64)))
w('nrrd_no_magic.nrrd', b'P5\n4 4\n255\n' + bytes(16))
w('nrrd_unknown_type.nrrd', nrrd([('type', 'quaternion'), ('dimension', '3'), ('sizes', '4 4 4'), ('encoding', 'raw')], bytes(64)))
w('nrrd_bzip2.nrrd', nrrd([('type', 'uint8'), ('dimension', '3'), ('sizes', '4 4 4'), ('encoding', 'bzip2')], bytes(64)))
w('nrrd_missing_file.nhdr', ''.join(['NRRD0004\n', 'type: uint8\n', 'dimension: 3\n', 'sizes: 4 4 4\n', 'encoding: raw\n', 'data file: nowhere.raw\n']))

def nifti(dims=(4, 4, 4), datatype=2, bitpix=8, sizeof=348, vox=352.0, data=None, magic=b'n+1\0'):
    h = bytearray(348)
    struct.pack_into('<i', h, 0, sizeof)
    nd = [len(dims)] + list(dims) + [1] * (7 - len(dims))
    struct.pack_into('<8h', h, 40, *nd)
    struct.pack_into('<hh', h, 70, datatype, bitpix)
    struct.pack_into('<8f', h, 76, 1, 1, 1, 1, 1, 1, 1, 1)
    struct.pack_into('<f', h, 108, vox)
    h[344:348] = magic
    n = 1
    for d in dims:
        n *= max(d, 0)
    body = bytes(4) + (data if data is not None else bytes(n * bitpix // 8))
    return bytes(h) + body
w('nifti_truncated.nii', nifti()[:100])
w('nifti_short_data.nii', nifti(data=bytes(10)))
w('nifti_bad_sizeof.nii', nifti(sizeof=123))
w('nifti_complex.nii', nifti(datatype=32, bitpix=64))
w('nifti_zero_dim.nii', nifti(dims=(4, 0, 4)))
w('nifti_huge_dims.nii', nifti(dims=(32767, 32767, 32767), datatype=64, bitpix=64, data=b''))
w('nifti_bad_gzip.nii.gz', b'\x1f\x8b\x08\x00' + b'\xff' * 40)

mh = lambda extra, data=b'': (f'ObjectType = Image\nNDims = 3\n{extra}ElementDataFile = LOCAL\n').encode() + data
w('mha_truncated.mha', mh('DimSize = 4 4 4\nElementType = MET_UCHAR\n', bytes(20)))
w('mha_unknown_type.mha', mh('DimSize = 4 4 4\nElementType = MET_COMPLEX\n', bytes(64)))
w('mha_non_numeric.mha', mh('DimSize = 4 x 4\nElementType = MET_UCHAR\n', bytes(64)))
w('mha_bad_zlib.mha', mh('DimSize = 4 4 4\nElementType = MET_UCHAR\nCompressedData = True\n', b'\x78\x9cnot-zlib-data'))
w('mhd_missing_raw.mhd', 'ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = missing.raw\n')
w('mha_one_sample.mha', mh('DimSize = 1 4 4\nElementType = MET_UCHAR\n', bytes(16)))

vtk = lambda dims, n, ty, body: f'# vtk DataFile Version 3.0\nbad\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS {dims}\nPOINT_DATA {n}\nSCALARS s {ty}\nLOOKUP_TABLE default\n{body}\n'
w('vtk_truncated.vtk', vtk('4 4 4', 64, 'float', ' '.join(['1'] * 10)))
w('vtk_lying_points.vtk', vtk('4 4 4', 99, 'float', ' '.join(['1'] * 64)))
w('vtk_polydata.vtk', '# vtk DataFile Version 3.0\nbad\nASCII\nDATASET POLYDATA\nPOINTS 0 float\n')
w('vtk_non_numeric.vtk', vtk('2 2 2', 8, 'float', '1 2 three 4 5 6 7 8'))
w('vtk_nan.vtk', vtk('2 2 2', 8, 'float', '1 2 nan 4 5 6 7 8'))

vti = lambda extent, fmt, body, extra='': f'<?xml version="1.0"?><VTKFile type="ImageData" byte_order="LittleEndian" header_type="UInt32"{extra}><ImageData WholeExtent="{extent}" Spacing="1 1 1"><Piece Extent="{extent}"><PointData Scalars="s"><DataArray type="UInt8" Name="s" format="{fmt}">{body}</DataArray></PointData></Piece></ImageData></VTKFile>'
w('vti_bad_base64.vti', vti('0 1 0 1 0 1', 'binary', '@@@@not base64@@@@'))
hdr = base64.b64encode(struct.pack('<4I', 1, 8, 8, 12)).decode()
w('vti_bad_zlib.vti', vti('0 1 0 1 0 1', 'binary', hdr + base64.b64encode(b'not-zlib-at').decode(), ' compressor="vtkZLibDataCompressor"'))
w('vti_not_xml.vti', '<VTKFile type="ImageData"><ImageData')
w('vti_huge_extent.vti', vti('0 4000000000 0 4000000000 0 4000000000', 'ascii', '0'))

slc_head = lambda dims, bits, comp: f'11111\n{dims} {bits}\n1 1 1\n1 6 0 {comp}\n1 1 X'.encode() + b'\x01\x02\x03'
w('slc_truncated.slc', slc_head('4 4 4', 8, 0) + bytes(20))
w('slc_bad_magic.slc', b'12345\n4 4 4 8\n')
w('slc_overlong_run.slc', slc_head('2 2 2', 8, 1) + b'5 X' + bytes([0x7f, 1, 0, 0, 0]) * 1)
w('slc_sixteen_bits.slc', slc_head('2 2 2', 16, 0) + bytes(16))

w('raw_short_4x4x4_uint8.raw', bytes(10))
w('raw_nameless.raw', bytes(64))

w('stack/stack.toml', '[volume]\nformat = "slices"\nslices = "s{}.raw"\nfirst = 1\ncount = 3\ndims = [2, 2, 3]\ntype = "u8"\n')
w('stack/s1.raw', bytes(4))
w('stack/s3.raw', bytes(4))
w('descriptor_unknown_key.toml', '[volume]\nformat = "raw"\nfile = "x.raw"\ndims = [2, 2, 2]\ntype = "u8"\nspacingg = [1, 1, 1]\n')
w('descriptor_wrong_type.toml', '[volume]\nformat = "raw"\nfile = "x.raw"\ndims = "big"\ntype = "u8"\n')

w('scene_unknown_key.toml', '[camera]\nazimth = 30\n')
w('scene_wrong_type.toml', '[image]\nwidth = "wide"\n')
w('scene_bad_fov.toml', '[camera]\nprojection = "persp"\nfov = 200\n')
w('tf_unsorted.toml', 'points = [[1.0, 0, 0, 0, 0.1], [0.5, 0, 0, 0, 0.2]]\n')
w('tf_nan.toml', 'points = [[0.0, 0, 0, 0, 0.1], [nan, 0, 0, 0, 0.2]]\n')
w('tf_negative_opacity.toml', 'points = [[0.0, 0, 0, 0, -0.1]]\n')
w('tf_unknown_key.toml', 'points = [[0.0, 0, 0, 0, 0.1]]\nnormalised = true\n')
w('importance_negative.toml', 'points = [[0.0, -1.0]]\n')

# DICOM (Part 10, explicit VR little endian), written element by element.
def elem(group, el, vr, value):
    if isinstance(value, str):
        value = value.encode()
        if len(value) % 2:
            value += b'\0' if vr == 'UI' else b' '
    head = struct.pack('<HH', group, el) + vr.encode()
    if vr in ('OB', 'OW', 'SQ', 'UN', 'UT'):
        return head + b'\0\0' + struct.pack('<I', len(value)) + value
    return head + struct.pack('<H', len(value)) + value
def dicom(elements, ts='1.2.840.10008.1.2.1', sop='1.2.840.10008.5.1.4.1.1.2'):
    meta = elem(2, 1, 'OB', b'\0\1') + elem(2, 2, 'UI', sop) + elem(2, 3, 'UI', '1.2.826.0.1.3680043.9.1') + elem(2, 0x10, 'UI', ts)
    return bytes(128) + b'DICM' + elem(2, 0, 'UL', struct.pack('<I', len(meta))) + meta + b''.join(elements)
def slice_(z, rows=4, cols=4, series='1.2.826.0.1.3680043.9.2', spp=1, pixels=None, frames=1):
    # frames > 1: a multi-frame grid placed by GridFrameOffsetVector, so the pixel data is decoded.
    e = [elem(0x20, 0x0E, 'UI', series), elem(0x20, 0x32, 'DS', f'0\\0\\{z}'), elem(0x20, 0x37, 'DS', '1\\0\\0\\0\\1\\0'),
         elem(0x28, 0x02, 'US', struct.pack('<H', spp)), elem(0x28, 0x04, 'CS', 'MONOCHROME2')]
    if frames > 1:
        e.append(elem(0x28, 0x08, 'IS', str(frames)))
    e += [elem(0x28, 0x10, 'US', struct.pack('<H', rows)), elem(0x28, 0x11, 'US', struct.pack('<H', cols)),
          elem(0x28, 0x30, 'DS', '1\\1'), elem(0x28, 0x100, 'US', struct.pack('<H', 16)), elem(0x28, 0x101, 'US', struct.pack('<H', 16)),
          elem(0x28, 0x102, 'US', struct.pack('<H', 15)), elem(0x28, 0x103, 'US', struct.pack('<H', 1))]
    if frames > 1:
        e.append(elem(0x3004, 0x0C, 'DS', '\\'.join(str(k) for k in range(frames))))
    return e + [elem(0x7FE0, 0x10, 'OW', pixels if pixels is not None else bytes(rows * cols * spp * 2 * frames))]
w('dicom_one_slice.dcm', dicom(slice_(0)))
w('dicom_truncated.dcm', dicom(slice_(0, frames=2))[:-20])
lying = bytearray(dicom(slice_(0, frames=2)))
struct.pack_into('<I', lying, len(lying) - 64 - 4, 0xFFFFFFF0)
w('dicom_lying_length.dcm', bytes(lying))
w('dicom_colour.dcm', dicom(slice_(0, spp=3)))
w('dicom_short_pixels.dcm', dicom(slice_(0, pixels=bytes(6), frames=2)))
w('dicom_no_offsets.dcm', dicom([e for e in slice_(0, frames=2) if not e.startswith(struct.pack('<HH', 0x3004, 0x0C))]))
w('dicom_jpeg2000.dcm', dicom(slice_(0, frames=2)[:-1] + [struct.pack('<HH', 0x7FE0, 0x10) + b'OB\0\0' + b'\xff\xff\xff\xff'
    + struct.pack('<HHI', 0xFFFE, 0xE000, 0) + struct.pack('<HHI', 0xFFFE, 0xE000, 8) + b'notj2k!!' + struct.pack('<HHI', 0xFFFE, 0xE0DD, 0)],
    ts='1.2.840.10008.1.2.4.90'))
# The same fragments under a tag that is not pixel data: the parser reads them as a sequence of data
# sets, and "notj2k!!" as an element header with no valid VR (the fuzzer's first find: claiming GB).
w('dicom_undefined_ob.dcm', dicom(slice_(0, frames=2)[:-1] + [struct.pack('<HH', 0x77E0, 0x10) + b'OB\0\0' + b'\xff\xff\xff\xff'
    + struct.pack('<HHI', 0xFFFE, 0xE000, 0) + struct.pack('<HHI', 0xFFFE, 0xE000, 8) + b'notj2k!!' + struct.pack('<HHI', 0xFFFE, 0xE0DD, 0)]))
# Pixel data of length 0 followed by items and a sequence delimiter whose length claims gigabytes,
# at the top level where no sequence is open (found by the fuzzer).
w('dicom_stray_delimiter.dcm', dicom(slice_(0, frames=2)[:-1] + [elem(0x7FE0, 0x10, 'OB', b'')
    + struct.pack('<HHI', 0xFFFE, 0xE000, 8) + b'notj2k!!' + struct.pack('<HHI', 0xFFFE, 0xE0DD, 0xC2C2C2C2)]))
# An element with no valid VR in an explicit-VR data set: the parser would read its length as
# implicit VR's, from the next four bytes (found by the fuzzer).
w('dicom_no_vr.dcm', dicom([struct.pack('<HH', 0x10, 0x10) + b'\0\0' + struct.pack('<H', 0) + struct.pack('<I', 0x40000000)] + slice_(0, frames=2)))
w('dicom_no_pixels.dcm', dicom(slice_(0, frames=2)[:-1]))
# A UL element 2 bytes long: the parser reads no value and takes the next bytes for a header.
ragged = dicom(slice_(0, frames=2))
at = ragged.index(struct.pack('<HH', 0x28, 0x103) + b'US')
w('dicom_ragged_length.dcm', ragged[:at + 4] + b'UL' + ragged[at + 6:])
for k, z in enumerate([0, 1, 1]):
    w(f'dicom_duplicate/s{k}.dcm', dicom(slice_(z)))
for k, z in enumerate([0, 1, 3]):
    w(f'dicom_uneven/s{k}.dcm', dicom(slice_(z)))
w('dicom_mixed_sizes/a.dcm', dicom(slice_(0)))
w('dicom_mixed_sizes/b.dcm', dicom(slice_(1, rows=8)))
# A DICOMDIR whose one image record names a file that is not there.
record = elem(4, 0x1430, 'CS', 'IMAGE') + elem(4, 0x1500, 'CS', 'IMAGES\\NOWHERE')
item = struct.pack('<HHI', 0xFFFE, 0xE000, len(record)) + record
w('dicomdir_missing/DICOMDIR', dicom([elem(4, 0x1220, 'SQ', item)], sop='1.2.840.10008.1.3.10'))
