//! A reader of single parameters straight from a C3D file's parameter section.
//!
//! `c3dio` parses the parameter section but moves the `FORCE_PLATFORM` group into its own structure and
//! loses the calibration matrices on the way (0.8: every plate's `cal_matrix` comes back `None`, and
//! the parameter is removed from [`c3dio::Parameters`]). This module walks the section itself (C3D
//! format: 4-byte header, then group and parameter records chained by offsets) and returns one named
//! parameter's numbers, so type-4 plates can be computed from their calibration matrix.

/// How numbers are stored (the 4th byte of the parameter section: 0x54 Intel, 0x55 DEC, 0x56 MIPS).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Processor {
    /// Little-endian IEEE floats.
    Intel,
    /// Little-endian integers, VAX F-floating numbers.
    Dec,
    /// Big-endian IEEE floats.
    Mips,
}

impl Processor {
    fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Mips => u16::from_be_bytes(b),
            _ => u16::from_le_bytes(b),
        }
    }

    fn i16(self, b: [u8; 2]) -> i16 {
        self.u16(b) as i16
    }

    fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Mips => f32::from_be_bytes(b),
            // VAX F-floating: the 16-bit halves are swapped relative to IEEE and the exponent is
            // biased by 129 instead of 127, i.e. the IEEE reading of the swapped bytes is 4 times
            // the value.
            Processor::Dec => f32::from_le_bytes([b[2], b[3], b[0], b[1]]) / 4.0,
        }
    }
}

/// The numbers of one parameter, with its dimensions (first index fastest, as in the file).
#[derive(Debug, Clone, PartialEq)]
pub struct RawParameter {
    /// Dimensions (empty for a scalar).
    pub dimensions: Vec<usize>,
    /// The values as numbers (bytes, integers and floats alike); empty for text.
    pub values: Vec<f64>,
}

/// Reads parameter `group:name` (case-insensitive) from the bytes of a whole C3D file; `None` when
/// the file has no such parameter or its parameter section is malformed.
pub fn read_parameter(file: &[u8], group: &str, name: &str) -> Option<RawParameter> {
    let start = (usize::from(*file.first()?)).checked_sub(1)? * 512;
    let section = file.get(start..)?;
    let processor = match *section.get(3)? {
        0x54 => Processor::Intel,
        0x55 => Processor::Dec,
        0x56 => Processor::Mips,
        _ => return None,
    };
    let blocks = usize::from(*section.get(2)?).max(1);
    let section = &section[..(blocks * 512).min(section.len())];
    // Pass 1: group ids by name; pass 2: the parameter. Records are few (hundreds).
    let mut group_id = None;
    let mut found = None;
    for pass in 0..2 {
        let mut i = 4usize;
        loop {
            let len = *section.get(i)? as i8;
            let id = *section.get(i + 1)? as i8;
            if len == 0 || id == 0 {
                break;
            }
            let n = usize::from(len.unsigned_abs());
            let rec_name = section.get(i + 2..i + 2 + n)?;
            let off_at = i + 2 + n;
            let next = processor.i16([*section.get(off_at)?, *section.get(off_at + 1)?]);
            let rec_name = String::from_utf8_lossy(rec_name).to_ascii_uppercase();
            if pass == 0 && id < 0 && rec_name.trim() == group.to_ascii_uppercase() {
                group_id = Some(-id);
            }
            if pass == 1 && Some(id) == group_id && rec_name.trim() == name.to_ascii_uppercase() {
                found = Some(off_at + 2);
                break;
            }
            if next <= 0 {
                break;
            }
            i = off_at + next as usize;
        }
        if pass == 0 && group_id.is_none() {
            return None;
        }
    }
    let mut i = found?;
    let kind = *section.get(i)? as i8;
    let ndim = usize::from(*section.get(i + 1)?);
    let dimensions: Vec<usize> = section
        .get(i + 2..i + 2 + ndim)?
        .iter()
        .map(|&d| usize::from(d))
        .collect();
    i += 2 + ndim;
    let count: usize = dimensions.iter().product();
    let values = match kind {
        -1 => Vec::new(),
        1 => section
            .get(i..i + count)?
            .iter()
            .map(|&b| f64::from(b))
            .collect(),
        2 => section
            .get(i..i + 2 * count)?
            .chunks_exact(2)
            .map(|c| f64::from(processor.i16([c[0], c[1]])))
            .collect(),
        4 => section
            .get(i..i + 4 * count)?
            .chunks_exact(4)
            .map(|c| f64::from(processor.f32([c[0], c[1], c[2], c[3]])))
            .collect(),
        _ => return None,
    };
    Some(RawParameter { dimensions, values })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A parameter section with group `FORCE_PLATFORM` (id 3) and a float parameter `CAL_MATRIX`
    /// of dimensions (2, 2), written the way C3D files are laid out.
    fn section(processor: u8, big_endian: bool) -> Vec<u8> {
        let mut f = vec![0u8; 512];
        f[0] = 2; // parameter section in block 2
        let mut s = vec![0u8, 0x50, 1, processor];
        let put16 = |s: &mut Vec<u8>, v: i16| {
            if big_endian {
                s.extend_from_slice(&v.to_be_bytes())
            } else {
                s.extend_from_slice(&v.to_le_bytes())
            }
        };
        // A decoy group and parameter with the same name in another group.
        for (gname, gid) in [("POINT", 1i8), ("FORCE_PLATFORM", 3)] {
            s.push(gname.len() as u8);
            s.push((-gid) as u8);
            s.extend_from_slice(gname.as_bytes());
            put16(&mut s, 3); // offset to the next record: 2 bytes + 1 description length byte
            s.push(0);
        }
        for (gid, vals) in [(1i8, [9.0f32, 9.0, 9.0, 9.0]), (3, [1.5, -2.0, 0.25, 4.0])] {
            s.push(10);
            s.push(gid as u8);
            s.extend_from_slice(b"CAL_MATRIX");
            put16(&mut s, 2 + 1 + 1 + 2 + 16 + 1);
            s.push(4);
            s.push(2);
            s.extend_from_slice(&[2, 2]);
            for v in vals {
                if big_endian {
                    s.extend_from_slice(&v.to_be_bytes())
                } else {
                    s.extend_from_slice(&v.to_le_bytes())
                }
            }
            s.push(0);
        }
        s.extend_from_slice(&[0, 0]);
        s.resize(512, 0);
        f.extend(s);
        f
    }

    #[test]
    fn reads_a_float_parameter_of_the_named_group() {
        for (proc_byte, be) in [(0x54, false), (0x56, true)] {
            let f = section(proc_byte, be);
            let p = read_parameter(&f, "force_platform", "cal_matrix").expect("found");
            assert_eq!(p.dimensions, vec![2, 2]);
            assert_eq!(p.values, vec![1.5, -2.0, 0.25, 4.0]);
            assert!(read_parameter(&f, "FORCE_PLATFORM", "ORIGIN").is_none());
            assert!(read_parameter(&f, "ANALOG", "CAL_MATRIX").is_none());
        }
    }

    #[test]
    fn truncated_or_foreign_bytes_give_none() {
        let f = section(0x54, false);
        assert!(read_parameter(&f[..600], "FORCE_PLATFORM", "CAL_MATRIX").is_none());
        assert!(read_parameter(&[], "FORCE_PLATFORM", "CAL_MATRIX").is_none());
        let mut bad = f.clone();
        bad[512 + 3] = 0x12;
        assert!(read_parameter(&bad, "FORCE_PLATFORM", "CAL_MATRIX").is_none());
    }

    #[test]
    fn dec_floats_are_vax_f_floating() {
        // 1.0 in VAX F-floating is stored as bytes 80 40 00 00 (exponent 129, halves swapped).
        assert_eq!(Processor::Dec.f32([0x80, 0x40, 0x00, 0x00]), 1.0);
        assert_eq!(Processor::Dec.f32([0x00, 0xC1, 0x00, 0x00]), -2.0);
    }
}
