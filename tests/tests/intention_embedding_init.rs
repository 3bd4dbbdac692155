//! `model.intention_embedding = "fourier"` starts the intention table at the Fourier
//! features of each bin's point (at the token embeddings' scale); the default stays random.

use burn::prelude::*;
use vlia_core::config_load::parse_config;
use vlia_train::RunSetup;
use vlia_train::config::ExperimentConfig;

fn table(embedding: &str) -> (Vec<f32>, RunSetup) {
    let text = format!(
        "[run]\nname = \"init\"\n[model]\npreset = \"tiny\"\nintention_embedding = \"{embedding}\"\n[world]\nimage_size = 32\n"
    );
    let registry = vlia_embodiments::builtin_registry();
    let config: ExperimentConfig = parse_config(&text, "init test", &registry).unwrap();
    let setup = RunSetup::new(&config, &registry).unwrap();
    let model = setup.init_model(&Device::flex()).unwrap();
    let values = model
        .intention_embed
        .weight
        .val()
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
    (values, setup)
}

#[test]
fn fourier_starts_the_table_at_the_bins_points_and_random_does_not() {
    let (fourier, setup) = table("fourier");
    let width = setup.model_config.vlm.decoder.width;
    let expected = vlia_heads::intention::fourier_table(
        setup.builder.head.as_ref(),
        width,
        vlia_backbones::gemma::embedding_std(width),
    )
    .unwrap();
    assert_eq!(fourier, expected);
    let (random, _) = table("random");
    assert_eq!(random.len(), expected.len());
    assert_ne!(random, expected);
}
