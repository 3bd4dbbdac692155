//! Renders a film strip of one scripted robot episode and one human clip, for a quick
//! look at what GazeWorld shows: `cargo run --release -p vlia-sim --example peek -- out.png`
use vlia_core::{ImageSize, LayoutKind};
use vlia_embodiments::aloha::Aloha;
use vlia_sim::eval::ClosedLoopConfig;
use vlia_sim::human_demo::{HumanDemoConfig, generate_clip};
use vlia_sim::preview::{contact_sheet, save_png, upscale};
use vlia_sim::render::Renderer;
use vlia_sim::robot_demo::record_robot_demo;
use vlia_sim::scene::Audience;

fn main() -> vlia_core::Result<()> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "peek.png".into());
    let mut r = Renderer::new(ImageSize::new(64, 64)?, vlia_sim::CAMERA_FOV_DEG)?;
    let demo = record_robot_demo(1, &ClosedLoopConfig::default(), &mut r)?;
    let aloha = Aloha::new(LayoutKind::ZeroPad);
    let mut tiles = Vec::new();
    for k in 0..8 {
        tiles.push(upscale(
            &demo.render(k * demo.frames.len() / 8, &mut r, &aloha),
            2,
        ));
    }
    let clip = generate_clip(
        1,
        Audience::HumanOnTask,
        r.intrinsics(),
        &HumanDemoConfig::default(),
    )?;
    for k in 0..8 {
        tiles.push(upscale(&clip.render(k * clip.frames.len() / 8, &mut r), 2));
    }
    save_png(&contact_sheet(&tiles, 8)?, std::path::Path::new(&out))
}
