//! Every reader rejects bad files with an error naming the file and the problem, and never panics:
//! truncated data, headers whose sizes disagree with the data, dims with a zero or a single sample,
//! unknown types, NaN/Inf samples (rejected by policy), and sizes whose product overflows.

mod common;

use bonvol::io::load;
use std::path::{Path, PathBuf};

struct Dir(tempfile::TempDir);

impl Dir {
    fn new() -> Dir {
        Dir(tempfile::tempdir().unwrap())
    }
    fn write(&self, name: &str, bytes: impl AsRef<[u8]>) -> PathBuf {
        let p = self.0.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }
}

/// Loading fails, and the message names the file (the header, or the data file it points to) and
/// contains `fragment`.
fn rejects(path: &Path, fragment: &str) {
    let msg = match std::panic::catch_unwind(|| load(path)) {
        Err(_) => panic!("{}: the reader panicked", path.display()),
        Ok(Ok(_)) => panic!("{}: loaded, expected an error containing '{fragment}'", path.display()),
        Ok(Err(e)) => e.to_string(),
    };
    let dir = path.parent().unwrap().to_string_lossy();
    assert!(msg.starts_with(&*dir), "message does not name the file: {msg}");
    assert!(msg.to_lowercase().contains(&fragment.to_lowercase()), "expected '{fragment}' in: {msg}");
    assert!(!msg.contains('\n'), "one line: {msg}");
}

fn f32_le(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn raw_toml(dims: &str, ty: &str, extra: &str) -> String {
    format!(
        "[volume]\nformat = \"raw\"\nfile = \"d.raw\"\ndims = {dims}\ntype = \"{ty}\"\nendian = \"little\"\n{extra}"
    )
}

#[test]
fn descriptor_raw_and_slices() {
    let d = Dir::new();
    d.write("d.raw", [0u8; 15]);
    rejects(&d.write("t.toml", raw_toml("[2, 2, 2]", "u16", "")), "truncated");
    d.write("d.raw", [0u8; 17]);
    rejects(&d.write("t.toml", raw_toml("[2, 2, 2]", "u16", "")), "size mismatch");
    rejects(&d.write("t.toml", raw_toml("[2, 1, 8]", "u8", "")), "at least 2 samples");
    rejects(&d.write("t.toml", raw_toml("[2, 0, 8]", "u8", "")), "at least 2 samples");
    rejects(&d.write("t.toml", raw_toml("[2, 2, 2]", "complex64", "")), "unknown type");
    rejects(&d.write("t.toml", raw_toml("[1099511627776, 1099511627776, 1099511627776]", "u8", "")), "over the limit");
    rejects(&d.write("t.toml", raw_toml("[2, 2, 2]", "u8", "spacingg = [1, 1, 1]\n")), "unknown field");
    rejects(&d.write("t.toml", raw_toml("[2, 2, 2]", "u8", "spacing = [1, -0.0, 1]\n")), "spacing");
    rejects(&d.write("t.toml", raw_toml("[2, 2]", "u8", "")), "3 or 4 entries");
    rejects(&d.write("t.toml", "[volume]\nformat = \"raw\"\ndims = \"big\"\n"), "[volume]");
    rejects(&d.write("t.toml", "volume = 3 ="), "t.toml");
    d.write("d.raw", f32_le(&[0.0, 1.0, f32::NAN, 3.0, 4.0, f32::INFINITY, 6.0, 7.0]));
    rejects(&d.write("t.toml", raw_toml("[2, 2, 2]", "f32", "")), "non-finite");
    // A slice stack with slice 2 missing.
    d.write("s1.raw", [0u8; 4]);
    d.write("s3.raw", [0u8; 4]);
    let t =
        "[volume]\nformat = \"slices\"\nslices = \"s{}.raw\"\nfirst = 1\ncount = 3\ndims = [2, 2, 3]\ntype = \"u8\"\n";
    rejects(&d.write("s.toml", t), "missing");
    d.write("s2.raw", [0u8; 5]);
    rejects(&d.write("s.toml", t), "size mismatch");
    rejects(&d.write("s.toml", t.replace("count = 3", "count = 4")), "does not match");
}

#[test]
fn nrrd() {
    let d = Dir::new();
    let h = |ty: &str, sizes: &str, enc: &str| {
        format!("NRRD0004\ntype: {ty}\ndimension: 3\nsizes: {sizes}\nendian: little\nencoding: {enc}\n\n")
    };
    rejects(&d.write("a.nrrd", format!("{}{}", h("uint8", "2 2 2", "raw"), "1234567")), "truncated");
    rejects(&d.write("a.nrrd", format!("{}{}", h("uint8", "2 2 2", "raw"), "123456789")), "size mismatch");
    rejects(&d.write("a.nrrd", format!("{}{}", h("uint8", "2 1 2", "raw"), "1234")), "at least 2 samples");
    rejects(&d.write("a.nrrd", format!("{}{}", h("uint8", "2 0 2", "raw"), "")), "at least 2 samples");
    rejects(&d.write("a.nrrd", format!("{}{}", h("quaternion", "2 2 2", "raw"), "12345678")), "type");
    rejects(&d.write("a.nrrd", h("uint8", "4294967296 4294967296 4294967296", "raw")), "over the limit");
    rejects(&d.write("a.nrrd", h("uint8", "2 2 -2", "raw")), "sizes");
    rejects(&d.write("a.nrrd", format!("{}{}", h("uint8", "2 2 2", "gzip"), "not gzip at all")), "corrupt");
    let mut nan = h("float", "2 2 2", "raw").into_bytes();
    nan.extend(f32_le(&[0.0, 1.0, 2.0, 3.0, f32::NAN, 5.0, 6.0, 7.0]));
    rejects(&d.write("a.nrrd", nan), "non-finite");
    rejects(
        &d.write(
            "b.nhdr",
            "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: s%d.raw 1 2 1\n",
        ),
        "missing",
    );
}

/// The real big-endian NIfTI file with patched fields (offsets from the NIfTI-1 header layout).
fn nifti_patched(d: &Dir, name: &str, patch: impl Fn(&mut Vec<u8>)) -> PathBuf {
    let mut b = std::fs::read(common::dataset("anatomical_be").join("anatomical.nii")).unwrap();
    patch(&mut b);
    d.write(name, b)
}

#[test]
fn nifti() {
    let d = Dir::new();
    let be16 = |b: &mut Vec<u8>, off: usize, v: i16| b[off..off + 2].copy_from_slice(&v.to_be_bytes());
    rejects(&nifti_patched(&d, "t.nii", |b| b.truncate(b.len() - 100)), "truncated");
    rejects(&nifti_patched(&d, "t.nii", |b| b.truncate(200)), "header");
    rejects(&nifti_patched(&d, "t.nii", |b| be16(b, 42, 1)), "at least 2 samples");
    rejects(&nifti_patched(&d, "t.nii", |b| be16(b, 44, 0)), "at least 2 samples");
    rejects(&nifti_patched(&d, "t.nii", |b| be16(b, 70, 32)), "datatype");
    rejects(
        &nifti_patched(&d, "t.nii", |b| {
            for off in [42, 44, 46] {
                be16(b, off, 32767);
            }
            be16(b, 70, 64);
            be16(b, 72, 64);
        }),
        "over the limit",
    );
    rejects(&nifti_patched(&d, "t.nii", |b| be16(b, 40, 9)), "dim[0] = 9");
    // bitpix must agree with the datatype (64 bits claimed for 16-bit voxels).
    rejects(&nifti_patched(&d, "t.nii", |b| be16(b, 72, 64)), "bitpix 64 disagrees");
    // float32 data (datatype 16) with a NaN in it.
    rejects(
        &nifti_patched(&d, "t.nii", |b| {
            be16(b, 70, 16);
            be16(b, 72, 32);
            for off in [42, 44, 46] {
                be16(b, off, 2);
            }
            b.truncate(352);
            for i in 0..8 {
                b.extend(if i == 5 { f32::NAN } else { i as f32 }.to_be_bytes());
            }
        }),
        "non-finite",
    );
    rejects(&d.write("u.nii.gz", b"\x1f\x8b\x08garbage"), "header");
}

#[test]
fn metaimage() {
    let d = Dir::new();
    let h = |dims: &str, ty: &str| {
        format!("ObjectType = Image\nNDims = 3\nDimSize = {dims}\nElementType = {ty}\nElementDataFile = v.raw\n")
    };
    d.write("v.raw", [0u8; 7]);
    rejects(&d.write("a.mhd", h("2 2 2", "MET_UCHAR")), "truncated");
    d.write("v.raw", [0u8; 9]);
    rejects(&d.write("a.mhd", h("2 2 2", "MET_UCHAR")), "size mismatch");
    rejects(&d.write("a.mhd", h("1 2 2", "MET_UCHAR")), "at least 2 samples");
    rejects(&d.write("a.mhd", h("2 2 2", "MET_COMPLEX")), "ElementType");
    rejects(&d.write("a.mhd", h("4294967296 4294967296 4294967296", "MET_UCHAR")), "over the limit");
    rejects(&d.write("a.mhd", h("2 2", "MET_UCHAR")), "DimSize");
    d.write("v.raw", f32_le(&[0.0, 1.0, 2.0, f32::NEG_INFINITY, 4.0, 5.0, 6.0, 7.0]));
    rejects(&d.write("a.mhd", h("2 2 2", "MET_FLOAT")), "non-finite");
    rejects(&d.write("a.mhd", "NDims = 3\n"), "ElementDataFile");
}

#[test]
fn vtk_legacy() {
    let d = Dir::new();
    let real = std::fs::read(common::dataset("hipip").join("ironProt.vtk")).unwrap();
    rejects(&d.write("t.vtk", &real[..real.len() - 1000]), "truncated");
    let text = |dims: &str, n: &str, ty: &str| {
        format!("# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS {dims}\nPOINT_DATA {n}\nSCALARS s {ty}\nLOOKUP_TABLE default\n0 1 2 3 4 5 6 7\n")
    };
    rejects(&d.write("t.vtk", text("2 2 2", "9", "float")), "POINT_DATA");
    rejects(&d.write("t.vtk", text("2 1 4", "8", "float")), "at least 2 samples");
    rejects(&d.write("t.vtk", text("2 2 2", "8", "complex")), "SCALARS type");
    rejects(&d.write("t.vtk", text("4294967296 4294967296 4294967296", "8", "float")), "over the limit");
    rejects(&d.write("t.vtk", text("2 2 2", "8", "float").replace("0 1 2", "0 nan 2")), "non-finite");
    rejects(&d.write("t.vtk", text("2 2 2", "8", "float").replace("0 1 2", "0 one 2")), "not a number");
}

#[test]
fn vti() {
    let d = Dir::new();
    let real = std::fs::read_to_string(common::dataset("hydrogen_orbital").join("hydrogen.vti")).unwrap();
    // Cut the base64 payload short.
    let cut = real.find("</DataArray>").unwrap();
    rejects(&d.write("t.vti", format!("{}{}", &real[..cut - 2000], &real[cut..])), "t.vti");
    rejects(
        &d.write("t.vti", real.replace("WholeExtent=\"0 63 0 63 0 63\"", "WholeExtent=\"0 63 0 0 0 63\"")),
        "at least 2 samples",
    );
    rejects(&d.write("t.vti", real.replace("type=\"Float32\"", "type=\"Complex\"")), "DataArray type");
    rejects(
        &d.write(
            "t.vti",
            real.replace("WholeExtent=\"0 63 0 63 0 63\"", "WholeExtent=\"0 4000000000 0 4000000000 0 63\""),
        ),
        "over the limit",
    );
    rejects(&d.write("t.vti", real.replace("<ImageData", "<Image")), "XML");
    let ascii = |body: &str| {
        format!("<VTKFile type=\"ImageData\"><ImageData WholeExtent=\"0 1 0 1 0 1\"><Piece><PointData><DataArray type=\"Float32\" format=\"ascii\">{body}</DataArray></PointData></Piece></ImageData></VTKFile>")
    };
    rejects(&d.write("t.vti", ascii("0 1 2 3 4 5 6 nan")), "non-finite");
    rejects(&d.write("t.vti", ascii("0 1 2 3")), "truncated");
}

#[test]
fn slc() {
    let d = Dir::new();
    let real = std::fs::read(common::dataset("neghip").join("neghip.slc")).unwrap();
    rejects(&d.write("t.slc", &real[..real.len() / 2]), "truncated");
    let head = |dims: &str, bits: u32| format!("11111\n{dims} {bits}\n1 1 1\n1 6 0 0\n1 1 X\x01\x02\x03");
    rejects(&d.write("t.slc", format!("{}{}", head("2 2 1", 8), "1234")), "at least 2 samples");
    rejects(&d.write("t.slc", format!("{}{}", head("2 2 2", 12), "12345678")), "bits");
    rejects(&d.write("t.slc", head("4000000000 4000000000 4000000000", 8)), "over the limit");
    rejects(&d.write("t.slc", format!("{}{}", head("2 2 2", 8), "1234567")), "truncated");
    rejects(&d.write("t.slc", "11112\n"), "magic");
}

#[test]
fn unknown_extensions_and_missing_files() {
    let d = Dir::new();
    rejects(&d.write("x.png", b"\x89PNG"), "unknown format");
    rejects(&d.0.path().join("nope.nrrd"), "cannot read");
    rejects(&d.write("z.raw", [0u8; 8]), "name like");
}

/// NRRD and MetaImage headers are checked against the file's length before their data is read: a
/// header over a sparse 2 GB file and a 64³ header followed by 2 GB of padding are refused at once.
#[test]
fn header_sizes_are_checked_before_reading() {
    let dir = tempfile::tempdir().unwrap();
    let nrrd = |sizes: &str| format!("NRRD0004\ntype: uint8\ndimension: 3\nsizes: {sizes}\nencoding: raw\n\n");
    let mha = |sizes: &str| format!("NDims = 3\nDimSize = {sizes}\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n");
    for (name, head, what) in [
        ("huge.nrrd", nrrd("2048 2048 1024"), "over the limit"),
        ("padded.nrrd", nrrd("64 64 64"), "size mismatch"),
        ("huge.mha", mha("2048 2048 1024"), "over the limit"),
        ("padded.mha", mha("64 64 64"), "size mismatch"),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, head).unwrap();
        std::fs::OpenOptions::new().write(true).open(&path).unwrap().set_len(2 << 30).unwrap();
        let start = std::time::Instant::now();
        let e = bonvol::io::load(&path).unwrap_err().to_string();
        assert!(e.contains(what), "{name}: {e}");
        assert!(start.elapsed().as_secs_f64() < 1.0, "{name}: {:?}", start.elapsed());
    }
}

/// A negative NRRD spacing is an axis running the other way: the volume is flipped along it, not
/// read as if the sign were not there.
#[test]
fn negative_spacing_flips_the_volume() {
    let dir = tempfile::tempdir().unwrap();
    let data: Vec<u8> = (0..27).collect();
    let write = |name: &str, spacings: &str| {
        let path = dir.path().join(name);
        let mut bytes =
            format!("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 3 3 3\nspacings: {spacings}\nencoding: raw\n\n")
                .into_bytes();
        bytes.extend(&data);
        std::fs::write(&path, bytes).unwrap();
        bonvol::io::load(&path).unwrap()
    };
    let plain = write("plain.nrrd", "1 1 1");
    let flipped = write("flipped.nrrd", "-1 1 2");
    assert_eq!(flipped.spacing(), [1.0, 1.0, 2.0]);
    for (x, y, z) in (0..3).flat_map(|z| (0..3).flat_map(move |y| (0..3).map(move |x| (x, y, z)))) {
        assert_eq!(flipped.data().get(flipped.index(x, y, z)), plain.data().get(plain.index(2 - x, y, z)));
    }
}

/// A NRRD axis whose kind holds components (an RGB or vector axis) is refused, not read as x or time.
#[test]
fn nrrd_component_axes_are_refused() {
    let d = Dir::new();
    let mut bytes =
        b"NRRD0004\ntype: uint8\ndimension: 4\nsizes: 3 4 4 4\nkinds: RGB-color domain domain domain\nencoding: raw\n\n"
            .to_vec();
    bytes.extend([0u8; 192]);
    rejects(&d.write("rgb.nrrd", bytes), "holds components");
    let mut plain =
        b"NRRD0004\ntype: uint8\ndimension: 4\nsizes: 3 4 4 4\nkinds: domain domain domain time\nencoding: raw\n\n"
            .to_vec();
    plain.extend([0u8; 192]);
    assert_eq!(load(&d.write("t.nrrd", plain)).unwrap().time_steps(), 4);
}

/// A detached header whose data file names a folder says so (not "missing").
#[test]
fn nrrd_data_file_naming_a_folder() {
    let d = Dir::new();
    std::fs::create_dir(d.0.path().join("sub")).unwrap();
    let h = d.write("d.nhdr", "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: sub\n");
    rejects(&h, "a folder");
}
