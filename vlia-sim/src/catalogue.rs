//! What GazeWorld scenes are made of: object shapes and colours, table surfaces,
//! backgrounds, and which of them robot demonstrations may use (the rest are
//! out-of-distribution for the robot, though human data may show them).

/// Object shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Shape {
    Cube,
    Sphere,
    Cylinder,
}

impl Shape {
    pub const ALL: [Shape; 3] = [Shape::Cube, Shape::Sphere, Shape::Cylinder];

    /// The word used in instructions.
    pub fn word(self) -> &'static str {
        match self {
            Shape::Cube => "cube",
            Shape::Sphere => "ball",
            Shape::Cylinder => "can",
        }
    }

    /// Horizontal half-size (half side of the cube, radius otherwise), metres.
    pub fn half_width(self) -> f64 {
        match self {
            Shape::Cube => 0.025,
            Shape::Sphere => 0.027,
            Shape::Cylinder => 0.024,
        }
    }

    /// Height of the object's centre above the table (its half-height), metres.
    pub fn centre_height(self) -> f64 {
        match self {
            Shape::Cube => 0.025,
            Shape::Sphere => 0.027,
            Shape::Cylinder => 0.0275,
        }
    }

    /// Radius of a sphere enclosing the object.
    pub fn bounding_radius(self) -> f64 {
        match self {
            Shape::Cube => 0.025 * 3f64.sqrt(),
            Shape::Sphere => 0.027,
            Shape::Cylinder => self.half_width().hypot(self.centre_height()),
        }
    }
}

/// Object colours.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Colour {
    Red,
    Green,
    Blue,
    Yellow,
    Purple,
    Orange,
}

impl Colour {
    pub const ALL: [Colour; 6] = [
        Colour::Red,
        Colour::Green,
        Colour::Blue,
        Colour::Yellow,
        Colour::Purple,
        Colour::Orange,
    ];

    pub fn word(self) -> &'static str {
        match self {
            Colour::Red => "red",
            Colour::Green => "green",
            Colour::Blue => "blue",
            Colour::Yellow => "yellow",
            Colour::Purple => "purple",
            Colour::Orange => "orange",
        }
    }

    /// Linear RGB albedo in [0, 1].
    pub fn rgb(self) -> [f32; 3] {
        match self {
            Colour::Red => [0.85, 0.12, 0.10],
            Colour::Green => [0.15, 0.70, 0.20],
            Colour::Blue => [0.12, 0.25, 0.85],
            Colour::Yellow => [0.92, 0.85, 0.15],
            Colour::Purple => [0.55, 0.20, 0.75],
            Colour::Orange => [0.95, 0.50, 0.10],
        }
    }
}

/// A shape in a colour: what an instruction names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ObjectKind {
    pub shape: Shape,
    pub colour: Colour,
}

impl ObjectKind {
    /// Every combination.
    pub fn all() -> Vec<ObjectKind> {
        Shape::ALL
            .iter()
            .flat_map(|&shape| {
                Colour::ALL
                    .iter()
                    .map(move |&colour| ObjectKind { shape, colour })
            })
            .collect()
    }

    /// Whether robot demonstrations may show this combination: half of them, in a
    /// checkerboard over (shape, colour), so every shape and every colour appears in robot
    /// data but only in some pairings. The others form the OOD-Object split.
    pub fn in_robot_data(self) -> bool {
        (self.shape as usize + self.colour as usize).is_multiple_of(2)
    }

    /// "red cube".
    pub fn name(self) -> String {
        format!("{} {}", self.colour.word(), self.shape.word())
    }
}

/// Table surfaces: a base colour and an optional checker of a second colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surface {
    pub base: [f32; 3],
    /// Second colour and checker cell size in metres.
    pub checker: Option<([f32; 3], f64)>,
}

/// Tables robot data is recorded on.
pub const ID_TABLES: [Surface; 2] = [
    Surface {
        base: [0.55, 0.40, 0.25],
        checker: None,
    },
    Surface {
        base: [0.50, 0.50, 0.52],
        checker: None,
    },
];

/// Tables never in robot data (OOD-Scene).
pub const OOD_TABLES: [Surface; 2] = [
    Surface {
        base: [0.20, 0.45, 0.30],
        checker: Some(([0.10, 0.30, 0.18], 0.08)),
    },
    Surface {
        base: [0.80, 0.78, 0.70],
        checker: Some(([0.35, 0.22, 0.15], 0.05)),
    },
];

/// Backgrounds (walls) behind the table for robot data.
pub const ID_BACKGROUNDS: [[f32; 3]; 2] = [[0.85, 0.82, 0.75], [0.70, 0.75, 0.80]];

/// Backgrounds never in robot data (OOD-Scene).
pub const OOD_BACKGROUNDS: [[f32; 3]; 2] = [[0.15, 0.18, 0.35], [0.45, 0.25, 0.25]];

/// Plate colour.
pub const PLATE_RGB: [f32; 3] = [0.95, 0.95, 0.95];
/// Plate radius and thickness, metres.
pub const PLATE_RADIUS: f64 = 0.065;
pub const PLATE_HEIGHT: f64 = 0.008;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_data_sees_every_shape_and_colour_but_not_every_pair() {
        let all = ObjectKind::all();
        let robot: Vec<_> = all.iter().filter(|k| k.in_robot_data()).collect();
        assert_eq!(robot.len(), 9);
        for shape in Shape::ALL {
            assert!(robot.iter().any(|k| k.shape == shape));
        }
        for colour in Colour::ALL {
            assert!(robot.iter().any(|k| k.colour == colour));
        }
    }
}
