//! Where a file says its index axes point in the patient, and the reordering that makes a volume's
//! x, y and z run toward the patient's left, back and head (DICOM's LPS).
//!
//! The renderers see index space scaled by the spacing, with no direction matrix. So a reader that
//! knows the orientation (DICOM's ImageOrientationPatient, NIfTI's sform or qform, NRRD's `space`
//! and `space directions`, MetaImage's `TransformMatrix`) records it with the samples in file order
//! ([`Volume::with_patient_axes`]), and [`crate::io::load`] reorders and flips them
//! ([`Volume::on_patient_axes`]), each index axis onto the patient axis it runs most nearly along.
//! The default view — from the front, z up, the patient's left on the image's right, as a
//! radiologist reads a coronal image — then stands a head upright whether it was acquired axial,
//! coronal or sagittal (an oblique one is shown along its nearest axes). Files without orientation
//! keep their order.

use super::{Volume, VolumeError};

/// The patient directions (LPS) of the volume's index axes x, y, z (any length).
pub type PatientAxes = [[f64; 3]; 3];
type Axes = PatientAxes;

/// The axes of a volume already on the patient axes.
const LPS: Axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Directions given in RAS (NIfTI's world, NRRD's `right-anterior-superior`) in LPS.
pub fn from_ras(axes: Axes) -> Axes {
    axes.map(|[x, y, z]| [-x, -y, z])
}

/// Whether every direction is finite and non-zero (else there is no orientation to follow).
fn is_usable(axes: &Axes) -> bool {
    axes.iter().all(|a| a.iter().all(|c| c.is_finite()) && a.iter().any(|&c| c != 0.0))
}

/// For each patient axis, the index axis most nearly along it and whether it runs backwards.
fn assignment(axes: &Axes) -> ([usize; 3], [bool; 3]) {
    let unit = axes.map(|a| {
        let n = a.iter().map(|c| c * c).sum::<f64>().sqrt();
        a.map(|c| c / n)
    });
    let mut source = [0usize; 3];
    let mut flip = [false; 3];
    let mut used = [false; 3];
    for j in 0..3 {
        let i =
            (0..3).filter(|&i| !used[i]).max_by(|&a, &b| unit[a][j].abs().total_cmp(&unit[b][j].abs())).unwrap_or(j);
        used[i] = true;
        source[j] = i;
        flip[j] = unit[i][j] < 0.0;
    }
    (source, flip)
}

/// Reorders and flips the samples (every time step alike) so index x, y and z run as near as the
/// axes allow toward the patient's left, back and head. Returns the samples, dims and spacing.
fn to_patient_axes(
    data: Vec<f32>,
    dims: [usize; 3],
    spacing: [f32; 3],
    axes: Axes,
) -> (Vec<f32>, [usize; 3], [f32; 3]) {
    let (source, flip) = assignment(&axes);
    if source == [0, 1, 2] && flip == [false; 3] {
        return (data, dims, spacing);
    }
    let new_dims = source.map(|i| dims[i]);
    let new_spacing = source.map(|i| spacing[i]);
    let per_step = dims.iter().product::<usize>();
    let mut out = Vec::with_capacity(data.len());
    let mut old = [0usize; 3];
    for step in data.chunks_exact(per_step) {
        for z in 0..new_dims[2] {
            for y in 0..new_dims[1] {
                for x in 0..new_dims[0] {
                    for (j, n) in [x, y, z].into_iter().enumerate() {
                        old[source[j]] = if flip[j] { new_dims[j] - 1 - n } else { n };
                    }
                    out.push(step[old[0] + dims[0] * (old[1] + dims[1] * old[2])]);
                }
            }
        }
    }
    (out, new_dims, new_spacing)
}

impl Volume {
    /// Records where the index axes point in the patient (LPS); directions that are not finite and
    /// non-zero say nothing, and leave the volume without an orientation.
    pub fn with_patient_axes(mut self, axes: Axes) -> Volume {
        self.patient_axes = is_usable(&axes).then_some(axes);
        self
    }

    /// Where the file said the index axes point in the patient, if it did.
    pub fn patient_axes(&self) -> Option<Axes> {
        self.patient_axes
    }

    /// The volume with its samples reordered onto the patient axes (as it is when it has no
    /// orientation or is already on them).
    pub fn on_patient_axes(self) -> Result<Volume, VolumeError> {
        let Some(axes) = self.patient_axes else { return Ok(self) };
        let (source, flip) = assignment(&axes);
        if source == [0, 1, 2] && flip == [false; 3] {
            return Ok(self);
        }
        let (steps, voxel_type) = (self.time_steps, self.voxel_type);
        let (data, dims, spacing) = to_patient_axes(self.data().to_vec(), self.dims, self.spacing, axes);
        Ok(Volume::new(dims, steps, spacing, voxel_type, data)?.with_patient_axes(LPS))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sagittal series (rows toward the back, columns toward the feet, slices toward the
    /// patient's right): reordered so x runs left, y back, z up, in every time step.
    #[test]
    fn a_sagittal_series_is_reordered_to_the_patient_axes() {
        let dims = [2, 3, 4];
        let data: Vec<f32> = (0..48).map(|k| k as f32).collect();
        let axes = [[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]];
        let (out, new_dims, spacing) = to_patient_axes(data.clone(), dims, [0.5, 0.7, 2.0], axes);
        assert_eq!(new_dims, [4, 2, 3]);
        assert_eq!(spacing, [2.0, 0.5, 0.7]);
        let old = |x: usize, y: usize, z: usize, t: usize| data[x + 2 * (y + 3 * (z + 4 * t))];
        for t in 0..2 {
            for z in 0..3 {
                for y in 0..2 {
                    for x in 0..4 {
                        // x (left) is the slice axis reversed, y (back) the rows, z (up) the columns reversed.
                        assert_eq!(out[x + 4 * (y + 2 * (z + 3 * t))], old(y, 2 - z, 3 - x, t), "({x}, {y}, {z}, {t})");
                    }
                }
            }
        }
        let axial = to_patient_axes(data.clone(), dims, [1.0; 3], [[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]]);
        assert_eq!((axial.0, axial.1), (data, dims), "an axial series stays as it is");
    }

    /// RAS directions point the other way along x and y in LPS; a slightly oblique axis still goes
    /// to the patient axis it runs nearest.
    #[test]
    fn ras_and_oblique_axes_map_to_their_nearest_patient_axis() {
        let lps = from_ras([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        assert_eq!(assignment(&lps), ([0, 1, 2], [true, true, false]));
        let oblique = [[0.1, 0.0, 0.99], [0.99, 0.0, -0.1], [0.0, -1.0, 0.0]];
        assert_eq!(assignment(&oblique), ([1, 2, 0], [false, true, false]));
        assert!(!is_usable(&[[0.0; 3], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]));
        assert!(!is_usable(&[[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]));
    }
}
