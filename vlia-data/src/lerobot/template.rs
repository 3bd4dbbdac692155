//! LeRobot's path templates are Python format strings
//! (`data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet`); this fills the two
//! forms they use, `{name}` and `{name:0Nd}`. Written by hand: no crate formats Python
//! format strings, and only these two forms occur.

use std::path::Path;

use crate::error::{DataError, Result};

/// The widest zero padding accepted: a file name component, not an allocation (the
/// templates LeRobot writes use 3 and 6).
const MAX_WIDTH: usize = 32;

/// A value to put into a template.
pub enum Arg<'a> {
    Int(usize),
    Text(&'a str),
}

/// `template` with each `{name}` / `{name:0Nd}` replaced by its value from `args`.
/// `info` is the file the template came from, for errors.
pub fn fill(template: &str, args: &[(&str, Arg)], info: &Path) -> Result<String> {
    let bad =
        |message: String| DataError::invalid(info, format!("path template `{template}`"), message);
    let mut out = String::with_capacity(template.len() + 16);
    let mut rest = template;
    while let Some(open) = rest.find('{') {
        out.push_str(&rest[..open]);
        let close = rest[open..]
            .find('}')
            .ok_or_else(|| bad("a `{` is never closed".into()))?
            + open;
        let field = &rest[open + 1..close];
        let (name, spec) = field.split_once(':').unwrap_or((field, ""));
        let value = args
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| v)
            .ok_or_else(|| bad(format!("unknown field `{name}`")))?;
        match (value, spec) {
            (Arg::Int(v), "") => out.push_str(&v.to_string()),
            (Arg::Int(v), spec) => {
                let width = spec
                    .strip_prefix('0')
                    .and_then(|s| s.strip_suffix('d'))
                    .and_then(|s| s.parse::<usize>().ok())
                    .ok_or_else(|| bad(format!("unsupported format `{spec}` (expected 0Nd)")))?;
                if width > MAX_WIDTH {
                    return Err(bad(format!(
                        "`{spec}` pads to {width} digits; at most {MAX_WIDTH} are accepted"
                    )));
                }
                out.push_str(&format!("{v:0width$}"));
            }
            (Arg::Text(t), "") => out.push_str(t),
            (Arg::Text(_), spec) => return Err(bad(format!("`{name}` is text, not `{spec}`"))),
        }
        rest = &rest[close + 1..];
    }
    out.push_str(rest);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fills_lerobot_templates() {
        let info = Path::new("meta/info.json");
        let v3 = fill(
            "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
            &[
                ("video_key", Arg::Text("observation.images.head")),
                ("chunk_index", Arg::Int(0)),
                ("file_index", Arg::Int(12)),
            ],
            info,
        )
        .unwrap();
        assert_eq!(v3, "videos/observation.images.head/chunk-000/file-012.mp4");
        let v21 = fill(
            "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            &[
                ("episode_chunk", Arg::Int(1)),
                ("episode_index", Arg::Int(1042)),
            ],
            info,
        )
        .unwrap();
        assert_eq!(v21, "data/chunk-001/episode_001042.parquet");
        assert!(fill("x/{nope}.parquet", &[], info).is_err());
        assert!(fill("x/{a:3x}", &[("a", Arg::Int(1))], info).is_err());
        // A huge width is refused, not allocated (a panic before).
        let huge = fill("x/{a:0100000000000d}", &[("a", Arg::Int(1))], info).unwrap_err();
        assert!(huge.to_string().contains("at most 32"), "{huge}");
    }
}
