//! Every reader on its real file from the shared data folder: dims, type and the checksum of the
//! decoded samples (re-serialised little-endian in the original type), as each dataset's toml states.

mod common;

use bonvol::io::load;
use bonvol::volume::Volume;
use common::{dataset, expected, sha256_hex};
use std::path::Path;

fn check(v: &Volume, dims: &[usize], voxel_type: &str, sha: &str, what: &str) {
    let mut got = v.dims().to_vec();
    if v.time_steps() > 1 {
        got.push(v.time_steps());
    }
    assert_eq!(got, dims, "{what}: dims");
    assert_eq!(v.voxel_type().name(), voxel_type, "{what}: type");
    assert_eq!(sha256_hex(&v.encode_le()), sha, "{what}: decoded checksum");
}

/// Loads the dataset through its folder (the `[volume]` descriptor) and checks it against its toml.
fn check_dataset(name: &str) -> Volume {
    let e = expected(name);
    let v = load(&dataset(name)).unwrap_or_else(|err| panic!("{name}: {err}"));
    check(&v, &e.dims, &e.voxel_type, &e.sha256, name);
    v
}

fn check_file(name: &str, file: &str) -> Volume {
    let e = expected(name);
    let p = dataset(name).join(file);
    let v = load(&p).unwrap_or_else(|err| panic!("{}: {err}", p.display()));
    check(&v, &e.dims, &e.voxel_type, &e.sha256, file);
    v
}

#[test]
fn descriptor_raw() {
    for name in
        ["neghip", "marschner_lobb", "fuel", "nucleon", "silicium", "bucky", "hydrogen_atom", "blunt_fin", "frog"]
    {
        check_dataset(name);
    }
}

#[test]
fn descriptor_slices_big_and_little_endian() {
    let v = check_dataset("cthead");
    assert_eq!(v.spacing(), [1.0, 1.0, 2.0]);
    assert_eq!(v.range(), (0.0, 3272.0));
    let v = check_dataset("headsq");
    assert_eq!(v.spacing(), [3.2, 3.2, 1.5]);
}

#[test]
fn raw_by_file_name_convention() {
    let v = check_file("neghip", "neghip_64x64x64_uint8.raw");
    assert_eq!(v.range(), (0.0, 255.0));
    check_file("silicium", "silicium_98x34x34_uint8.raw");
}

#[test]
fn nrrd_attached_gzip_and_detached_slice_list() {
    check_file("neghip", "neghip.nrrd");
    let v = check_file("cthead", "cthead.nhdr");
    assert_eq!(v.spacing(), [1.0, 1.0, 2.0]);
}

#[test]
fn nifti_gzip_4d_and_big_endian() {
    let v = check_dataset("fmri_example4d");
    assert_eq!(v.time_steps(), 2);
    let sp = v.spacing();
    assert!((sp[0] - 2.0).abs() < 1e-5 && (sp[1] - 2.0).abs() < 1e-5 && (sp[2] - 2.2).abs() < 1e-5, "{sp:?}");
    let v = check_dataset("anatomical_be");
    assert_eq!(v.range(), (-610.0, 30393.0));
}

#[test]
fn metaimage_vtk_legacy_and_vti() {
    let v = check_dataset("head_mr");
    assert_eq!(v.spacing(), [4.0, 4.0, 4.0]);
    check_dataset("hipip");
    let v = check_dataset("hydrogen_orbital");
    assert_eq!(v.range(), (0.0, 1.0));
}

#[test]
fn slc_rle_and_the_embryo_quirk() {
    check_dataset("embryo");
    // neghip.slc is 66³: the raw 64³ grid with a one-voxel zero border.
    let slc = load(&dataset("neghip").join("neghip.slc")).unwrap();
    assert_eq!(slc.dims(), [66, 66, 66]);
    assert_eq!(sha256_hex(&slc.encode_le()), "a8032bb45132a1a87a0ef5989c37f7946fa42846c6016af5dddbbdb6fd3ec4cc");
    let raw = load(&dataset("neghip")).unwrap();
    for z in 0..64 {
        for y in 0..64 {
            for x in 0..64 {
                assert_eq!(slc.data()[slc.index(x + 1, y + 1, z + 1)], raw.data()[raw.index(x, y, z)]);
            }
        }
    }
}

/// Shared datasets in formats no reader handles yet: DICOM (issue #18).
const NOT_YET_READ: [&str; 1] = ["dicom_pcir"];

#[test]
fn every_shared_dataset_loads_from_its_folder() {
    // Guards against a dataset added to shared/data that no reader handles.
    let root = common::data_dir();
    let mut n = 0;
    for entry in std::fs::read_dir(&root).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if NOT_YET_READ.contains(&name.as_str()) {
                // Refused with a one-line reason, never loaded as something else.
                let e = bonvol::io::load(&p).expect_err("a format bonvol does not read yet");
                assert!(!e.to_string().contains('\n'), "{name}: {e}");
                continue;
            }
            check_dataset(&name);
            n += 1;
        }
    }
    assert!(n >= 17, "expected the 17 shared datasets, found {n} in {}", root.display());
    assert!(Path::new(&root).is_dir());
}
