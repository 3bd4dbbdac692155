//! The embodiment registry: config names -> factories. Open to registration from any
//! crate, so users add robots without touching VLIA.

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::embodiment::{Embodiment, LayoutKind};
use crate::error::{CoreError, Result};

/// Builds an embodiment for a layout.
pub type EmbodimentFactory = Arc<dyn Fn(LayoutKind) -> Result<Arc<dyn Embodiment>> + Send + Sync>;

/// What the registry knows about one embodiment before building it.
#[derive(Clone)]
pub struct RegistryEntry {
    pub name: String,
    /// One line for listings.
    pub description: String,
    /// Layouts the factory accepts.
    pub layouts: Vec<LayoutKind>,
    factory: EmbodimentFactory,
}

impl RegistryEntry {
    /// The offered layouts as config names, comma-separated.
    pub fn layout_names(&self) -> String {
        self.layouts
            .iter()
            .map(|l| l.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl std::fmt::Debug for RegistryEntry {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RegistryEntry")
            .field("name", &self.name)
            .field("description", &self.description)
            .field("layouts", &self.layouts)
            .finish_non_exhaustive()
    }
}

/// Maps embodiment names to factories.
#[derive(Clone, Debug, Default)]
pub struct Registry {
    entries: BTreeMap<String, RegistryEntry>,
}

impl Registry {
    /// An empty registry (`vlia_embodiments::builtin_registry()` gives one with the
    /// built-in bodies).
    pub fn new() -> Self {
        Self::default()
    }

    /// Registers a factory under `name`. Names are lowercase identifiers
    /// (`[a-z0-9_]+`); registering a name twice is an error.
    pub fn register(
        &mut self,
        name: &str,
        description: &str,
        layouts: &[LayoutKind],
        factory: impl Fn(LayoutKind) -> Result<Arc<dyn Embodiment>> + Send + Sync + 'static,
    ) -> Result<()> {
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        {
            return Err(CoreError::invalid(format!(
                "embodiment name `{name}` must be a non-empty lowercase identifier ([a-z0-9_])"
            )));
        }
        if layouts.is_empty() {
            return Err(CoreError::invalid(format!(
                "embodiment `{name}` must offer at least one layout"
            )));
        }
        if self.entries.contains_key(name) {
            return Err(CoreError::DuplicateEmbodiment(name.to_string()));
        }
        self.entries.insert(
            name.to_string(),
            RegistryEntry {
                name: name.to_string(),
                description: description.to_string(),
                layouts: layouts.to_vec(),
                factory: Arc::new(factory),
            },
        );
        Ok(())
    }

    /// The entry for `name`, or an error listing what is registered.
    pub fn entry(&self, name: &str) -> Result<&RegistryEntry> {
        self.entries
            .get(name)
            .ok_or_else(|| CoreError::UnknownEmbodiment {
                name: name.to_string(),
                known: self.names().join(", "),
            })
    }

    /// Builds `name` with `layout`. Errors for unknown names and unsupported layouts, and
    /// when the factory returns a body whose name differs from the registered one.
    pub fn build(&self, name: &str, layout: LayoutKind) -> Result<Arc<dyn Embodiment>> {
        let entry = self.entry(name)?;
        if !entry.layouts.contains(&layout) {
            return Err(CoreError::invalid(format!(
                "embodiment `{name}` offers layouts [{}], not `{}`",
                entry.layout_names(),
                layout.as_str()
            )));
        }
        let built = (entry.factory)(layout)?;
        if built.name() != name {
            return Err(CoreError::invalid(format!(
                "the factory registered as `{name}` built an embodiment named `{}`",
                built.name()
            )));
        }
        Ok(built)
    }

    /// Whether `name` is registered.
    pub fn contains(&self, name: &str) -> bool {
        self.entries.contains_key(name)
    }

    /// Registered names, sorted.
    pub fn names(&self) -> Vec<String> {
        self.entries.keys().cloned().collect()
    }

    /// All entries, sorted by name.
    pub fn entries(&self) -> impl Iterator<Item = &RegistryEntry> {
        self.entries.values()
    }
}
