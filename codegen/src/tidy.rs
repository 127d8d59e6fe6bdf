//! Tidies the emitted tokens before they are formatted: integer literals without the `usize`
//! suffix that `quote!` gives interpolated indices (`q[1]`, not `q[1usize]`; the type is
//! inferred everywhere they stand), and doc comments with their leading space (`/// Phase`,
//! not `///Phase`); and, on the parsed file, no unused bindings ([`unused_bindings`]).

use proc_macro2::{Delimiter, Group, Literal, TokenStream, TokenTree};
use quote::ToTokens;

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

/// Every function of `file` (in modules and impls too) without unused bindings, so that the
/// generated code needs no `#[allow(unused_variables)]`: the emitters open each body with
/// `let c = &model.c;` (the hoisted coefficients), dropped here where the body names no
/// coefficient, and a parameter the body does not use (`qd` of a guard that depends on
/// positions only) is renamed `_qd`.
pub fn unused_bindings(file: &mut syn::File) {
    items(&mut file.items);
}

fn items(items: &mut [syn::Item]) {
    for item in items {
        match item {
            syn::Item::Fn(f) => function(&mut f.sig, &mut f.block),
            syn::Item::Mod(m) => {
                if let Some((_, content)) = &mut m.content {
                    self::items(content);
                }
            }
            syn::Item::Impl(i) => {
                for it in &mut i.items {
                    if let syn::ImplItem::Fn(f) = it {
                        function(&mut f.sig, &mut f.block);
                    }
                }
            }
            _ => {}
        }
    }
}

fn function(sig: &mut syn::Signature, block: &mut syn::Block) {
    let opens_with_coefficients = block.stmts.first().is_some_and(binds_coefficients);
    if opens_with_coefficients && !names(&block.stmts[1..], "c") {
        block.stmts.remove(0);
    }
    for input in &mut sig.inputs {
        let syn::FnArg::Typed(arg) = input else {
            continue;
        };
        let syn::Pat::Ident(p) = &mut *arg.pat else {
            continue;
        };
        let name = p.ident.to_string();
        if !name.starts_with('_') && !names(&block.stmts, &name) {
            p.ident = syn::Ident::new(&format!("_{name}"), p.ident.span());
        }
    }
}

/// `let c = &<something>.c;`.
fn binds_coefficients(stmt: &syn::Stmt) -> bool {
    let syn::Stmt::Local(local) = stmt else {
        return false;
    };
    let syn::Pat::Ident(p) = &local.pat else {
        return false;
    };
    let Some(init) = &local.init else {
        return false;
    };
    let syn::Expr::Reference(r) = &*init.expr else {
        return false;
    };
    p.ident == "c"
        && matches!(&*r.expr, syn::Expr::Field(f) if matches!(&f.member, syn::Member::Named(m) if m == "c"))
}

/// True if `stmts` use the variable `name`: the identifier, not as a field (`x.name`) and not
/// as a field name in a struct expression or a binding's name before its type (`name: …`).
fn names(stmts: &[syn::Stmt], name: &str) -> bool {
    fn is_punct(t: Option<&TokenTree>, c: char, alone: bool) -> bool {
        matches!(t, Some(TokenTree::Punct(p)) if p.as_char() == c
            && (!alone || p.spacing() == proc_macro2::Spacing::Alone))
    }
    fn walk(tokens: TokenStream, name: &str) -> bool {
        let tokens: Vec<TokenTree> = tokens.into_iter().collect();
        tokens.iter().enumerate().any(|(i, t)| match t {
            TokenTree::Ident(id) => {
                id == name
                    && !(i > 0 && is_punct(tokens.get(i - 1), '.', false))
                    && !is_punct(tokens.get(i + 1), ':', true)
            }
            TokenTree::Group(g) => walk(g.stream(), name),
            _ => false,
        })
    }
    stmts.iter().any(|s| walk(s.to_token_stream(), name))
}

#[cfg(test)]
mod tests {
    use super::{tidy, unused_bindings};

    #[test]
    fn unused_coefficients_and_parameters_leave_no_binding() {
        let mut file: syn::File = syn::parse_quote! {
            fn guard(model: &Model, q: &V, qd: &V) -> f64 {
                let c = &model.c;
                q[0] - 1.0
            }
            fn gradient(model: &Model, q: &V, qd: &V) -> G {
                G { q: V::zeros(), qd: V::zeros(), x: model.q }
            }
            mod m {
                impl T for S {
                    fn f(model: &Model, q: &V) -> f64 {
                        let c = &model.c;
                        c[0] * q[1]
                    }
                }
            }
        };
        unused_bindings(&mut file);
        let text = quote::ToTokens::to_token_stream(&file).to_string();
        assert!(
            text.contains("fn guard (_model : & Model , q : & V , _qd : & V)"),
            "{text}"
        );
        assert!(text.contains("{ q [0] - 1.0 }"), "{text}");
        // field names and field accesses are no uses
        assert!(
            text.contains("fn gradient (model : & Model , _q : & V , _qd : & V)"),
            "{text}"
        );
        assert!(text.contains("fn f (model : & Model , q : & V)"), "{text}");
        assert!(text.contains("let c = & model . c ;"), "{text}");
    }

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
