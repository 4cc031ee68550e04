//! The calibration file (docs/ARCHITECTURE.md: "a calibrated base direction"): the
//! chord between the marker centroids on a frame of the straight finger at
//! 0 kPa, kept in `<data_dir>/camera-calibration.json` across restarts.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// What the file holds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Calibration {
    base_dir_rad: f64,
}

/// Where the calibration is stored.
#[derive(Debug, Clone)]
pub(super) struct CalibrationStore {
    file: PathBuf,
}

impl CalibrationStore {
    /// The store in `data_dir`.
    pub(super) fn in_dir(data_dir: &Path) -> Self {
        Self { file: data_dir.join("camera-calibration.json") }
    }

    /// The file's path (for messages).
    pub(super) fn path(&self) -> &Path {
        &self.file
    }

    /// The stored base direction (rad). A missing, unreadable or malformed
    /// file, or a value that is not finite, is no calibration: the camera
    /// then asks to be calibrated instead of measuring on a wrong base.
    pub(super) fn load(&self) -> Option<f64> {
        std::fs::read_to_string(&self.file).ok().and_then(|t| serde_json::from_str::<Calibration>(&t).ok()).map(|c| c.base_dir_rad).filter(|b| b.is_finite())
    }

    /// Stores `base_dir_rad`, replacing what was there.
    pub(super) fn save(&self, base_dir_rad: f64) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(&Calibration { base_dir_rad }).unwrap_or_default();
        std::fs::write(&self.file, text + "\n")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store() -> (tempfile::TempDir, CalibrationStore) {
        let dir = tempfile::tempdir().unwrap();
        let s = CalibrationStore::in_dir(dir.path());
        (dir, s)
    }

    #[test]
    fn no_file_is_no_calibration() {
        let (_dir, s) = store();
        assert_eq!(s.load(), None);
    }

    #[test]
    fn a_saved_base_is_loaded_again() {
        let (_dir, s) = store();
        s.save(-1.25).unwrap();
        assert_eq!(s.load(), Some(-1.25));
        assert!(std::fs::read_to_string(s.path()).unwrap().contains("\"base_dir_rad\": -1.25"));
    }

    #[test]
    fn a_bad_file_is_no_calibration() {
        let (_dir, s) = store();
        for text in ["", "not json", "{\"base_dir_rad\": \"east\"}", "{\"other\": 1.0}", "[]", "null"] {
            std::fs::write(s.path(), text).unwrap();
            assert_eq!(s.load(), None, "{text:?}");
        }
    }

    #[test]
    fn saving_where_there_is_no_directory_fails() {
        let (dir, _) = store();
        let s = CalibrationStore::in_dir(&dir.path().join("missing"));
        assert!(s.save(0.5).is_err());
        assert_eq!(s.load(), None);
    }
}
