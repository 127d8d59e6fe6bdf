//! Tidies the emitted tokens before they are formatted: integer literals without the `usize`
//! suffix that `quote!` gives interpolated indices (`q[1]`, not `q[1usize]`; the type is
//! inferred everywhere they stand), and doc comments with their leading space (`/// Phase`,
//! not `///Phase`).

use proc_macro2::{Delimiter, Group, Literal, TokenStream, TokenTree};

/// `tokens` with those two changes, everything else as it was.
pub fn tidy(tokens: TokenStream) -> TokenStream {
    tokens
        .into_iter()
        .map(|tt| match tt {
            TokenTree::Literal(l) => TokenTree::Literal(unsuffixed(l)),
            TokenTree::Group(g) => {
                let inner = tidy(g.stream());
                let inner = if g.delimiter() == Delimiter::Bracket {
                    spaced_doc(inner)
                } else {
                    inner
                };
                let mut group = Group::new(g.delimiter(), inner);
                group.set_span(g.span());
                TokenTree::Group(group)
            }
            other => other,
        })
        .collect()
}

/// `4usize` as `4`; any other literal unchanged.
fn unsuffixed(l: Literal) -> Literal {
    let text = l.to_string();
    match text.strip_suffix("usize").map(str::parse::<usize>) {
        Some(Ok(n)) => {
            let mut out = Literal::usize_unsuffixed(n);
            out.set_span(l.span());
            out
        }
        _ => l,
    }
}

/// The inside of an attribute `doc = "text"` with the text starting with a space.
fn spaced_doc(inner: TokenStream) -> TokenStream {
    let items: Vec<TokenTree> = inner.clone().into_iter().collect();
    let [TokenTree::Ident(name), TokenTree::Punct(eq), TokenTree::Literal(text)] = items.as_slice()
    else {
        return inner;
    };
    if name != "doc" || eq.as_char() != '=' {
        return inner;
    }
    let Ok(value) = syn::parse_str::<syn::LitStr>(&text.to_string()).map(|s| s.value()) else {
        return inner;
    };
    if value.is_empty() || value.starts_with(' ') {
        return inner;
    }
    let mut spaced = Literal::string(&format!(" {value}"));
    spaced.set_span(text.span());
    [
        TokenTree::Ident(name.clone()),
        TokenTree::Punct(eq.clone()),
        TokenTree::Literal(spaced),
    ]
    .into_iter()
    .collect()
}

#[cfg(test)]
mod tests {
    use super::tidy;

    #[test]
    fn indices_lose_their_suffix_and_docs_gain_their_space() {
        let i = 3usize;
        let tokens = quote::quote! {
            #[doc = "Phase"]
            fn f(q: &[f64; #i]) -> f64 { q[#i] + 2.5f64 + 7i128 as f64 }
        };
        let text = tidy(tokens).to_string();
        assert!(text.contains("q [3]") || text.contains("q[3]"), "{text}");
        assert!(text.contains("; 3]"), "{text}");
        assert!(!text.contains("usize"), "{text}");
        assert!(text.contains("\" Phase\""), "{text}");
        // other suffixes are the code's own
        assert!(text.contains("2.5f64") && text.contains("7i128"), "{text}");
    }
}
