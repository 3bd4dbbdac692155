//! An openpi-style observation (a msgpack map) read into a VLIA [`Observation`], every
//! field checked with a message that names it: `images/<key>` (uint8, CHW or HWC, any
//! size: the policy fits them to the model), `state` (the embodiment's native
//! proprioception), `prompt`, optional `embodiment` and optional `gaze` (a pixel of the
//! gaze camera's image to steer with).

use rmpv::Value;
use vlia_core::excerpt::excerpt;
use vlia_core::sample::Views;
use vlia_core::{GazePoint, Image, ImageSize, Observation};

use super::numpy_msgpack::{NdArray, as_number, as_text, get, key_name};

/// One embodiment the server accepts.
#[derive(Clone, Debug, PartialEq)]
pub struct ServedEmbodiment {
    pub name: String,
    pub state_dim: usize,
    pub action_dim: usize,
}

/// What the server accepts.
#[derive(Clone, Debug, PartialEq)]
pub struct ServeSpec {
    /// The model's input size (reported in the metadata; requests may send any size).
    pub image_size: ImageSize,
    /// The key under `images` of the gaze camera (the head camera).
    pub image_key: String,
    /// The model's other cameras, each read from `images/<name>` when the request has
    /// it and masked out when it does not. Other cameras of a request are not used.
    pub views: Vec<String>,
    pub embodiments: Vec<ServedEmbodiment>,
    /// Used when a request names none.
    pub default_embodiment: String,
    /// Whether a request's `gaze` can steer: the served model predicts intention tokens
    /// before acting (CoT on, an intention head). Otherwise a `gaze` is refused rather
    /// than ignored.
    pub steerable: bool,
}

/// A checked request: the observation in the request's own pixels.
#[derive(Clone, Debug)]
pub struct Request {
    pub observation: Observation,
}

/// Reads a decoded request frame.
pub fn parse(value: &Value, spec: &ServeSpec) -> Result<Request, String> {
    let Value::Map(map) = value else {
        return Err("the request must be a msgpack map (a dict of observations)".into());
    };
    let embodiment = match get(map, "embodiment") {
        None | Some(Value::Nil) => spec.default_embodiment.clone(),
        Some(v) => as_text(v)
            .ok_or("`embodiment` must be a string")?
            .to_string(),
    };
    let served = spec
        .embodiments
        .iter()
        .find(|e| e.name == embodiment)
        .ok_or_else(|| {
            format!(
                "unknown embodiment `{}`; this checkpoint serves: {}",
                excerpt(&embodiment),
                spec.embodiments
                    .iter()
                    .map(|e| e.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?;

    let images = match get(map, "images") {
        Some(Value::Map(images)) => images,
        _ => {
            return Err(format!(
                "missing key `images` (a dict of camera images holding `{}`)",
                spec.image_key
            ));
        }
    };
    let image = read_image(images, &spec.image_key)?.ok_or_else(|| {
        let sent: Vec<_> = images.iter().filter_map(|(k, _)| key_name(k)).collect();
        format!(
            "missing image `images/{}` (the gaze camera; `vlia serve --image-key` names another); the request has: {}",
            spec.image_key,
            excerpt(&sent.join(", "))
        )
    })?;
    let mut views = Views::new();
    for name in &spec.views {
        if let Some(view) = read_image(images, name)? {
            views.insert(name.clone(), view);
        }
    }
    let state = read_state(map, served)?;
    let instruction = match get(map, "prompt") {
        Some(v) => as_text(v).ok_or("`prompt` must be a string")?.to_string(),
        None => return Err("missing key `prompt` (the instruction, a string)".into()),
    };
    let intention = match get(map, "gaze") {
        None | Some(Value::Nil) => None,
        Some(_) if !spec.steerable => {
            return Err("`gaze` steers the intention the model acts on, and this server predicts none (CoT off, or a model without an intention head): drop `gaze`, or serve a CoT model with `--cot true`".into());
        }
        Some(v) => Some(read_gaze(v, image.size())?),
    };
    Ok(Request {
        observation: Observation {
            image,
            views,
            instruction,
            embodiment,
            state,
            intention,
        },
    })
}

/// The camera `images/<key>`, if the request has it.
fn read_image(images: &[(Value, Value)], key: &str) -> Result<Option<Image>, String> {
    let Some(value) = get(images, key) else {
        return Ok(None);
    };
    let what = format!("`images/{key}`");
    let array = NdArray::from_value(value)
        .map_err(|e| format!("{what}: {e}"))?
        .ok_or_else(|| format!("{what} must be a numpy array"))?;
    let bytes = array.as_u8().map_err(|e| format!("{what}: {e}"))?;
    // A shape with 3 at both ends (an image 3 pixels tall or wide) is read as CHW, the
    // layout openpi's clients send.
    let (height, width, chw) = match array.shape[..] {
        [h, w, 3] if h != 3 => (h, w, false),
        [3, h, w] => (h, w, true),
        [h, w, 3] => (h, w, false),
        _ => {
            return Err(format!(
                "{what} has shape {:?}; expected [3, H, W] (CHW) or [H, W, 3] (HWC)",
                array.shape
            ));
        }
    };
    // Checked before any indexing: a shape whose product overflows cannot match the data.
    let pixels = height
        .checked_mul(width)
        .filter(|p| p.checked_mul(3) == Some(bytes.len()))
        .ok_or_else(|| {
            format!(
                "{what} has shape {:?} but holds {} bytes",
                array.shape,
                bytes.len()
            )
        })?;
    let size = ImageSize::new(
        u32::try_from(width).map_err(|_| format!("{what} is too wide"))?,
        u32::try_from(height).map_err(|_| format!("{what} is too tall"))?,
    )
    .map_err(|e| format!("{what}: {e}"))?;
    let hwc = if chw {
        (0..pixels)
            .flat_map(|i| (0..3).map(move |c| bytes[c * pixels + i]))
            .collect()
    } else {
        bytes.to_vec()
    };
    Image::new(size, hwc)
        .map(Some)
        .map_err(|e| format!("{what}: {e}"))
}

fn read_state(map: &[(Value, Value)], served: &ServedEmbodiment) -> Result<Vec<f32>, String> {
    let value = get(map, "state").ok_or_else(|| {
        format!(
            "missing key `state` ({}'s native proprioception, {} values)",
            served.name, served.state_dim
        )
    })?;
    let array = NdArray::from_value(value)
        .map_err(|e| format!("`state`: {e}"))?
        .ok_or("`state` must be a numpy array")?;
    let values = array.to_f32().map_err(|e| format!("`state`: {e}"))?;
    if array.shape.len() != 1 || values.len() != served.state_dim {
        return Err(format!(
            "`state` has shape {:?}; {} takes [{}]",
            array.shape, served.name, served.state_dim
        ));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "`state[{i}]` is {}; states must be finite",
            values[i]
        ));
    }
    Ok(values)
}

/// A steering pixel of the gaze camera's image (of `source` size).
fn read_gaze(value: &Value, source: ImageSize) -> Result<GazePoint, String> {
    let xy: Vec<f64> = match NdArray::from_value(value).map_err(|e| format!("`gaze`: {e}"))? {
        Some(array) => array
            .to_f32()
            .map_err(|e| format!("`gaze`: {e}"))?
            .into_iter()
            .map(f64::from)
            .collect(),
        None => match value {
            Value::Array(items) => items
                .iter()
                .map(as_number)
                .collect::<Option<_>>()
                .ok_or("`gaze` must hold two numbers, x and y in pixels")?,
            _ => return Err("`gaze` must be [x, y] in pixels of the request's image".into()),
        },
    };
    let [x, y] = xy[..] else {
        return Err(format!(
            "`gaze` has {} values; expected [x, y] in pixels",
            xy.len()
        ));
    };
    if !(x.is_finite() && y.is_finite())
        || x < 0.0
        || y < 0.0
        || x > f64::from(source.width)
        || y > f64::from(source.height)
    {
        return Err(format!(
            "`gaze` ({x}, {y}) is not a pixel of the {}x{} image",
            source.width, source.height
        ));
    }
    Ok(GazePoint::new(x as f32, y as f32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numpy_msgpack::{decode, encode};

    fn spec(size: u32) -> ServeSpec {
        ServeSpec {
            image_size: ImageSize::new(size, size).unwrap(),
            image_key: "cam_high".into(),
            views: Vec::new(),
            embodiments: vec![ServedEmbodiment {
                name: "aloha".into(),
                state_dim: 14,
                action_dim: 14,
            }],
            default_embodiment: "aloha".into(),
            steerable: true,
        }
    }

    /// A frame packed by openpi-client's own `msgpack_numpy` (tests/fixtures/make_openpi_frame.py):
    /// byte-string array keys, a CHW uint8 camera, a float64 state, a numpy scalar.
    #[test]
    fn reads_the_frame_openpi_client_packs() {
        let frame = include_bytes!("../tests/fixtures/openpi_frame.msgpack");
        let request = parse(&decode(frame).unwrap(), &spec(6)).unwrap();
        let obs = &request.observation;
        assert_eq!(obs.instruction, "put the red cube on the plate");
        assert_eq!(obs.embodiment, "aloha");
        let expected_state: Vec<f32> = (0..14)
            .map(|i| (-1.0 + 2.0 * i as f64 / 13.0) as f32)
            .collect();
        assert_eq!(obs.state, expected_state);
        // A 6x4 CHW camera, kept at its own size (the policy fits it to the model).
        assert_eq!(obs.image.size(), ImageSize::new(6, 4).unwrap());
        // CHW value at (c, y, x) was (c*24 + y*6 + x) * 5 % 256.
        let (c, y, x) = (2usize, 3usize, 4usize);
        let got = obs.image.data()[(y * 6 + x) * 3 + c];
        assert_eq!(got, ((c * 24 + y * 6 + x) * 5 % 256) as u8);
        let gaze = obs.intention.unwrap();
        assert!(
            (gaze.x - 2.5).abs() < 1e-6 && (gaze.y - 1.5).abs() < 1e-6,
            "{gaze:?}"
        );
    }

    /// A request with `camera` as `cam_high`, ALOHA's zero state and a prompt, through
    /// msgpack and the parser.
    fn one_camera_request(camera: NdArray) -> Result<Request, String> {
        let value = Value::Map(vec![
            (
                Value::from("images"),
                Value::Map(vec![(Value::from("cam_high"), camera.to_value())]),
            ),
            (
                Value::from("state"),
                NdArray::from_f32(vec![14], &[0.0; 14]).to_value(),
            ),
            (Value::from("prompt"), Value::from("lift the cube")),
        ]);
        parse(&decode(&encode(&value)).unwrap(), &spec(5))
    }

    #[test]
    fn chw_and_hwc_cameras_give_the_same_observation() {
        let (w, h) = (5usize, 4usize);
        let hwc: Vec<u8> = (0..w * h * 3).map(|i| (i * 11 % 256) as u8).collect();
        let chw: Vec<u8> = (0..3)
            .flat_map(|c| (0..w * h).map(move |p| (c, p)))
            .map(|(c, p)| hwc[p * 3 + c])
            .collect();
        let request = |camera: NdArray| one_camera_request(camera).unwrap();
        let a = request(NdArray::from_u8(vec![h, w, 3], hwc));
        let b = request(NdArray::from_u8(vec![3, h, w], chw));
        assert_eq!(a.observation.image, b.observation.image);
    }

    /// A server whose model predicts no intention refuses a steering `gaze` instead of
    /// acting without it; a steerable one takes it.
    #[test]
    fn a_gaze_is_refused_where_it_could_not_steer() {
        let value = Value::Map(vec![
            (
                Value::from("images"),
                Value::Map(vec![(
                    Value::from("cam_high"),
                    NdArray::from_u8(vec![5, 5, 3], vec![0; 75]).to_value(),
                )]),
            ),
            (
                Value::from("state"),
                NdArray::from_f32(vec![14], &[0.0; 14]).to_value(),
            ),
            (Value::from("prompt"), Value::from("lift the cube")),
            (
                Value::from("gaze"),
                Value::Array(vec![Value::from(2.0), Value::from(3.0)]),
            ),
        ]);
        let mut no_cot = spec(5);
        no_cot.steerable = false;
        let err = parse(&value, &no_cot).unwrap_err();
        assert!(
            err.contains("`gaze`") && err.contains("--cot true"),
            "{err}"
        );
        let steered = parse(&value, &spec(5)).unwrap();
        assert_eq!(
            steered.observation.intention,
            Some(GazePoint::new(2.0, 3.0))
        );
    }

    /// A long `embodiment` is quoted by its start and length, not echoed whole.
    #[test]
    fn a_megabyte_name_is_not_echoed_whole() {
        let name = "a".repeat(1 << 20);
        let value = Value::Map(vec![(
            Value::from("embodiment"),
            Value::from(name.as_str()),
        )]);
        let err = parse(&value, &spec(5)).unwrap_err();
        assert!(
            err.contains("(1048576 bytes)") && err.len() < 400,
            "{}",
            err.len()
        );
    }

    /// A CHW shape whose product overflows, over a few bytes: an error naming the shape,
    /// never an index out of bounds.
    #[test]
    fn an_image_shape_that_overflows_is_refused() {
        for shape in [
            vec![3, 4_293_939_527, 1_431_998_437],
            vec![4_293_939_527, 1_431_998_437, 3],
        ] {
            let camera = NdArray {
                dtype: "|u1".into(),
                shape: shape.clone(),
                data: vec![7; 4096],
            };
            let err = one_camera_request(camera).unwrap_err();
            assert!(err.contains("images/cam_high"), "{shape:?}: {err}");
        }
    }
}
