//! Every reader on its real file from the shared data folder: dims, type and the checksum of the
//! decoded samples in the file's order (re-serialised little-endian in the original type), as each
//! dataset's toml states; and the reordering onto the patient axes the file's orientation asks for.

mod common;

use bonvol::io::{load, load_as_stored};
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
    let v = load_as_stored(&dataset(name), None).unwrap_or_else(|err| panic!("{name}: {err}"));
    check(&v, &e.dims, &e.voxel_type, &e.sha256, name);
    v
}

fn check_file(name: &str, file: &str) -> Volume {
    let e = expected(name);
    let p = dataset(name).join(file);
    let v = load_as_stored(&p, None).unwrap_or_else(|err| panic!("{}: {err}", p.display()));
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

/// anatomical_be's sform is diag(−2, 2, 2) in RAS: x runs toward the patient's left and y toward
/// the front, so on the patient axes (LPS) y is reversed and nothing else moves.
#[test]
fn nifti_sform_reorders_onto_the_patient_axes() {
    let stored = load_as_stored(&dataset("anatomical_be"), None).unwrap();
    let axes = stored.patient_axes().expect("the file has an sform");
    assert_eq!(axes, [[2.0, 0.0, 0.0], [0.0, -2.0, 0.0], [0.0, 0.0, 2.0]]);
    let shown = load(&dataset("anatomical_be")).unwrap();
    let [nx, ny, nz] = stored.dims();
    assert_eq!(shown.dims(), [nx, ny, nz]);
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                assert_eq!(shown.data().get(shown.index(x, y, z)), stored.data().get(stored.index(x, ny - 1 - y, z)));
            }
        }
    }
    // A file without orientation loads as stored.
    let raw = load(&dataset("head_mr")).unwrap();
    assert!(raw.patient_axes().is_none());
    assert_eq!(raw.data().to_vec(), load_as_stored(&dataset("head_mr"), None).unwrap().data().to_vec());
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
                assert_eq!(slc.data().get(slc.index(x + 1, y + 1, z + 1)), raw.data().get(raw.index(x, y, z)));
            }
        }
    }
}

/// The `dicom_pcir` toml's entry for one of its items.
fn dicom_entry(item: &str) -> toml::Table {
    let text = std::fs::read_to_string(dataset("dicom_pcir").join("dicom_pcir.toml")).unwrap();
    let t: toml::Table = text.parse().unwrap();
    t[item].as_table().unwrap().clone()
}

fn dims_of(t: &toml::Table) -> Vec<usize> {
    t["dims"].as_array().unwrap().iter().map(|v| v.as_integer().unwrap() as usize).collect()
}

/// CT5N: five slices sorted by position along the normal, HU after the rescale, the toml's checksums
/// of both the rescaled and the stored values.
#[test]
fn dicom_ct_series_in_hounsfield_units() {
    let e = dicom_entry("CT5N");
    let v = load(&dataset("dicom_pcir").join("CT5N")).unwrap();
    assert_eq!(v.dims().to_vec(), dims_of(&e));
    assert_eq!(v.spacing(), [0.488281, 0.488281, 2.5]);
    assert_eq!(v.range(), (-888.0, 85.0));
    assert_eq!(v.voxel_type().name(), "f32");
    assert_eq!(sha256_hex(&v.encode_le()), e["rescaled_f32_sha256"].as_str().unwrap());
    // RescaleIntercept −1024, slope 1: the stored int16 values back.
    let stored: Vec<u8> = v.data().values().flat_map(|x| ((x + 1024.0) as i16).to_le_bytes()).collect();
    assert_eq!(sha256_hex(&stored), e["stored_sha256"].as_str().unwrap());
}

/// The slice order comes from positions, not names: the same slices under names in the reverse
/// order of their positions load to the same volume.
#[test]
fn dicom_slices_are_ordered_by_position_not_name() {
    let e = dicom_entry("CT5N");
    let dir = tempfile::tempdir().unwrap();
    let order: Vec<&str> = e["files_in_order"].as_array().unwrap().iter().map(|f| f.as_str().unwrap()).collect();
    for (k, name) in order.iter().enumerate() {
        let renamed = format!("{:02}.dcm", order.len() - k);
        std::fs::copy(dataset("dicom_pcir").join("CT5N").join(name), dir.path().join(renamed)).unwrap();
    }
    let v = load(dir.path()).unwrap();
    assert_eq!(sha256_hex(&v.encode_le()), e["rescaled_f32_sha256"].as_str().unwrap());
}

/// RT dose: one multi-frame file placed by GridFrameOffsetVector, values in Gy (× DoseGridScaling).
#[test]
fn dicom_multi_frame_dose_grid() {
    let e = dicom_entry("rtdose");
    let v = load(&dataset("dicom_pcir").join("rtdose.dcm")).unwrap();
    assert_eq!(v.dims().to_vec(), dims_of(&e));
    assert_eq!(v.spacing(), [10.0, 10.0, 5.0]);
    let scale = 1e-6;
    let (lo, hi) = v.range();
    assert!((lo as f64 - e["stored_min"].as_integer().unwrap() as f64 * scale).abs() < 1e-6, "{lo}");
    assert!((hi as f64 - e["stored_max"].as_integer().unwrap() as f64 * scale).abs() < 1e-6, "{hi}");
    let stored: Vec<u8> = v.data().values().flat_map(|x| ((x as f64 / scale).round() as u32).to_le_bytes()).collect();
    assert_eq!(sha256_hex(&stored), e["stored_sha256"].as_str().unwrap());
}

/// What is not one regular volume is refused with one line: MR700's oblique, unevenly spaced
/// images, one lone slice, and a folder of two series until one is chosen.
#[test]
fn dicom_refusals_and_series_choice() {
    let root = dataset("dicom_pcir");
    for (p, why) in [(root.join("MR700"), "not a regular volume"), (root.join("MR_small.dcm"), "one 64×64 image")] {
        let e = load(&p).expect_err("not a volume").to_string();
        assert!(e.contains(why) && !e.contains('\n'), "{}: {e}", p.display());
    }
    let e = load(&root).expect_err("two series").to_string();
    assert!(e.contains("2 series here") && e.contains("1.2.777.777.77.7.7777.7777"), "{e}");
    let series = bonvol::io::dicom_series(&root).unwrap().unwrap();
    assert_eq!(series.iter().map(|s| (s.modality.as_str(), s.frames)).collect::<Vec<_>>(), [("RTDOSE", 15), ("MR", 1)]);
    let v = bonvol::io::load_series(&root, Some("1.2.777.777.77.7.7777.7777")).unwrap();
    assert_eq!(v.dims(), [10, 10, 15]);
    let e = bonvol::io::load_series(&root, Some("9.9")).expect_err("no such series").to_string();
    assert!(e.contains("no series 9.9"), "{e}");
    let e = bonvol::io::load_series(&dataset("neghip"), Some("9.9")).expect_err("not DICOM").to_string();
    assert!(e.contains("only DICOM"), "{e}");
}

#[test]
fn every_shared_dataset_loads_from_its_folder() {
    // Guards against a dataset added to shared/data that no reader handles.
    let root = common::data_dir();
    let mut n = 0;
    for entry in std::fs::read_dir(&root).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            if name == "dicom_pcir" {
                // Several DICOM series (tested above): refused until one is chosen.
                let e = bonvol::io::load(&p).expect_err("several series");
                assert!(e.to_string().contains("--series"), "{name}: {e}");
                continue;
            }
            check_dataset(&name);
            n += 1;
        }
    }
    assert!(n >= 17, "expected the 17 shared datasets, found {n} in {}", root.display());
    assert!(Path::new(&root).is_dir());
}

/// A DICOMDIR (written here with the dicom crates) whose image records point at CT5N's slices in a
/// subfolder: the same volume as the folder itself.
#[test]
fn dicom_dicomdir_points_at_its_images() {
    use dicom_core::value::{DataSetSequence, PrimitiveValue};
    use dicom_core::{DataElement, VR};
    use dicom_dictionary_std::tags;
    use dicom_object::{FileMetaTableBuilder, InMemDicomObject};
    let e = dicom_entry("CT5N");
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("CT")).unwrap();
    let mut records = Vec::new();
    for f in e["files_in_order"].as_array().unwrap().iter().rev() {
        let name = f.as_str().unwrap();
        std::fs::copy(dataset("dicom_pcir").join("CT5N").join(name), dir.path().join("CT").join(name)).unwrap();
        records.push(InMemDicomObject::from_element_iter([
            DataElement::new(tags::DIRECTORY_RECORD_TYPE, VR::CS, PrimitiveValue::from("IMAGE")),
            DataElement::new(tags::REFERENCED_FILE_ID, VR::CS, PrimitiveValue::Strs(["CT".into(), name.into()].into())),
        ]));
    }
    let dicomdir = InMemDicomObject::from_element_iter([DataElement::new(
        tags::DIRECTORY_RECORD_SEQUENCE,
        VR::SQ,
        DataSetSequence::from(records),
    )])
    .with_meta(
        FileMetaTableBuilder::new()
            .transfer_syntax("1.2.840.10008.1.2.1")
            .media_storage_sop_class_uid("1.2.840.10008.1.3.10")
            .media_storage_sop_instance_uid("1.2.826.0.1.3680043.9.3"),
    )
    .unwrap();
    dicomdir.write_to_file(dir.path().join("DICOMDIR")).unwrap();
    for p in [dir.path().to_path_buf(), dir.path().join("DICOMDIR")] {
        let v = load(&p).unwrap_or_else(|err| panic!("{}: {err}", p.display()));
        assert_eq!(sha256_hex(&v.encode_le()), e["rescaled_f32_sha256"].as_str().unwrap());
    }
}
