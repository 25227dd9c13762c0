//! Reading the SVG pictures the commands write, as XML: the file must parse, its root must be
//! an `svg` element whose `width`, `height` and `viewBox` agree, and its marks (every element
//! below the root, with its attributes and text) are there to be counted by the tests.

use std::path::Path;

/// One element of the picture: its tag, its attributes and its text (trimmed).
pub struct Mark {
    pub tag: String,
    attrs: Vec<(String, String)>,
    pub text: String,
}

impl Mark {
    /// The attribute's value, or `""` where the element has none.
    pub fn attr(&self, name: &str) -> &str {
        self.attrs
            .iter()
            .find(|(n, _)| n == name)
            .map_or("", |(_, v)| v)
    }

    /// The attribute read as a number (panics with the element where it is not one).
    pub fn num(&self, name: &str) -> f64 {
        self.attr(name).parse().unwrap_or_else(|_| {
            panic!("<{}> has no number in `{name}`: {:?}", self.tag, self.attrs)
        })
    }

    /// How many points a `polyline` or `polygon` has.
    pub fn points(&self) -> usize {
        self.attr("points").split_whitespace().count()
    }
}

/// A parsed picture: its size in pixels and its marks in document order.
pub struct Svg {
    pub width: u32,
    pub height: u32,
    pub marks: Vec<Mark>,
}

impl Svg {
    /// Parses the file, checks the root (`svg`, width and height positive, viewBox
    /// `0 0 width height`) and collects the marks.
    pub fn read(path: &Path) -> Svg {
        let text =
            std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let doc = roxmltree::Document::parse(&text)
            .unwrap_or_else(|e| panic!("{} is not well-formed XML: {e}", path.display()));
        let root = doc.root_element();
        assert_eq!(root.tag_name().name(), "svg", "{}", path.display());
        let size = |name: &str| -> u32 {
            root.attribute(name)
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{}: the svg has no {name}", path.display()))
        };
        let (width, height) = (size("width"), size("height"));
        assert!(
            width > 0 && height > 0,
            "{}: {width} x {height}",
            path.display()
        );
        assert_eq!(
            root.attribute("viewBox"),
            Some(format!("0 0 {width} {height}").as_str()),
            "{}: the viewBox is not the picture's size",
            path.display()
        );
        let marks = root
            .descendants()
            .skip(1)
            .filter(|n| n.is_element())
            .map(|n| Mark {
                tag: n.tag_name().name().to_string(),
                attrs: n
                    .attributes()
                    .map(|a| (a.name().to_string(), a.value().to_string()))
                    .collect(),
                text: n.text().unwrap_or("").trim().to_string(),
            })
            .collect();
        Svg {
            width,
            height,
            marks,
        }
    }

    /// The marks with this tag.
    pub fn of<'a>(&'a self, tag: &'a str) -> impl Iterator<Item = &'a Mark> + 'a {
        self.marks.iter().filter(move |m| m.tag == tag)
    }

    /// The texts of the `text` marks.
    pub fn texts(&self) -> Vec<&str> {
        self.of("text").map(|m| m.text.as_str()).collect()
    }
}
