//! PNG from the SVG: resvg and tiny-skia (pure Rust) rasterise the same document
//! that is written as SVG, antialiased, so the two are one picture. Text uses the
//! committed font only, loaded from memory and mapped to `sans-serif` (no system
//! fonts, so the output is the same on every machine).

use std::sync::OnceLock;

use resvg::{tiny_skia, usvg};

/// The family name of the committed font.
const FAMILY: &str = "DejaVu Sans";

/// The font resolver with the committed font as `sans-serif` (built once).
fn fonts() -> &'static usvg::FontdbResolver {
    static FONTS: OnceLock<usvg::FontdbResolver> = OnceLock::new();
    FONTS.get_or_init(|| {
        usvg::FontdbResolver::new(|| {
            let mut db = usvg::fontdb::Database::new();
            db.load_font_data(crate::plot::FONT.to_vec());
            db.set_sans_serif_family(FAMILY);
            db
        })
    })
}

/// `svg` rendered at `scale` pixels per SVG pixel, on white.
pub fn rasterise(svg: &str, scale: f32) -> Result<tiny_skia::Pixmap, String> {
    let options = usvg::Options { font_family: FAMILY.into(), ..usvg::Options::default() };
    let resolvers = usvg::Resolvers { font: fonts(), ..usvg::Resolvers::default() };
    let tree = usvg::Tree::from_str(svg, &options, &resolvers).map_err(|e| e.to_string())?;
    let size = tree.size();
    let (w, h) = ((size.width() * scale).round() as u32, (size.height() * scale).round() as u32);
    let mut pixmap = tiny_skia::Pixmap::new(w, h).ok_or_else(|| format!("cannot make a {w}×{h} image"))?;
    pixmap.fill(tiny_skia::Color::WHITE);
    resvg::render(&tree, tiny_skia::Transform::from_scale(scale, scale), &mut pixmap.as_mut());
    Ok(pixmap)
}

/// `svg` as PNG bytes at `scale`.
pub fn png(svg: &str, scale: f32) -> Result<Vec<u8>, String> {
    rasterise(svg, scale)?.encode_png().map_err(|e| e.to_string())
}
